"""Training of spinetwin's spinous-process localizer (heatmap + region head).

Reads the dataset layout that ``spinetwin dataset`` writes (``labels.jsonl`` and
``frames/*.png``); the frames it makes are synthetic B-mode images, and every figure
this package reports on them is a figure on synthetic data.
"""

REGIONS = ("gap", "lumbar", "sacrum", "thoracic")
"""Region classes in the order of the model's ``region_logits`` (the core's
``RegionClass::ALL``)."""

FRAME_W, FRAME_H = 640, 480
"""Frame size the exported model takes (px)."""

MM_PER_PX_LATERAL = 80.0 / 640.0
"""Lateral pixel size of the default probe (80 mm over 640 px)."""

MM_PER_PX_AXIAL = 60.0 / 480.0
"""Axial pixel size of the default probe (60 mm depth over 480 px)."""
