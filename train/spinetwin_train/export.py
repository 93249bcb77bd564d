"""Export to ONNX with the contract the Rust core checks.

Contract (also in ``assets/models/README.md``):
- input ``frame``: float32 (1, 1, 480, 640), pixel value / 255, row 0 at the probe face;
- output ``heatmap``: float32 (1, 1, H, H); the peak is the spinous-process tip, its
  value the confidence; heatmap pixel centres map to the frame by
  ``u = (x + 0.5) * 640 / H - 0.5``, ``v = (y + 0.5) * 480 / H - 0.5``;
- output ``region_logits``: float32 (1, 4), classes in ``spinetwin.region_classes`` order;
- metadata (``metadata_props``): ``spinetwin.contract`` = ``localizer-v1``,
  ``spinetwin.input`` ("1x1x480x640 float32 pixel/255"), ``spinetwin.frame_size``
  ("640x480"), ``spinetwin.network_input_size``, ``spinetwin.heatmap_size``,
  ``spinetwin.region_classes`` (comma separated), ``spinetwin.preset``,
  ``spinetwin.training`` (JSON: what data trained it), ``spinetwin.graph`` (``fast-v1``:
  the transposed convolutions written in their sub-pixel form, see ``fastgraph``).
"""

import json

import onnx
import torch

from . import FRAME_H, FRAME_W, REGIONS
from .fastgraph import make_fast
from .model import ExportedLocalizer


def export(net, preset, path: str, provenance: dict) -> None:
    """Write `net` (eval mode) wrapped with the fixed resize to `path`."""
    model = ExportedLocalizer(net.eval(), preset.input_size).eval()
    dummy = torch.zeros(1, 1, FRAME_H, FRAME_W)
    torch.onnx.export(
        model,
        (dummy,),
        path,
        dynamo=False,
        input_names=["frame"],
        output_names=["heatmap", "region_logits"],
        opset_version=17,
    )
    m = onnx.load(path)
    meta = {
        "spinetwin.contract": "localizer-v1",
        "spinetwin.input": "1x1x480x640 float32 pixel/255",
        "spinetwin.frame_size": f"{FRAME_W}x{FRAME_H}",
        "spinetwin.network_input_size": str(preset.input_size),
        "spinetwin.heatmap_size": str(preset.heatmap_size),
        "spinetwin.region_classes": ",".join(REGIONS),
        "spinetwin.preset": preset.name,
        "spinetwin.training": json.dumps(provenance),
    }
    for k, v in meta.items():
        p = m.metadata_props.add()
        p.key, p.value = k, v
    m.producer_name = "spinetwin-train"
    make_fast(m)
    onnx.save(m, path)
