"""Write the small ONNX files the Rust tests load (untrained, tiny preset):
``localizer-onnx/tests/fixtures/tiny-localizer.onnx`` keeps the contract,
``localizer-onnx/tests/fixtures/wrong-heatmap-size.onnx`` says a heatmap size it does not have, and
``localizer-onnx/tests/fixtures/no-contract.onnx`` has no contract metadata, and
``input-224.onnx``, ``input-3-channels.onnx`` and ``input-dynamic.onnx`` declare an input
other than the contract's 1x1x480x640 (the weights are the good one's: only the
declaration differs).
Run: ``python train/make_fixtures.py`` (from the repository root)."""

import os

import onnx
import torch

from spinetwin_train.export import export
from spinetwin_train.model import LocalizerNet
from spinetwin_train.presets import PRESETS

out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "localizer-onnx", "tests", "fixtures")
os.makedirs(out, exist_ok=True)
torch.manual_seed(0)
p = PRESETS["tiny"]
net = LocalizerNet(p).eval()
good = os.path.join(out, "tiny-localizer.onnx")
export(net, p, good, {"data": "none: an untrained test fixture"})
m = onnx.load(good)
for q in m.metadata_props:
    if q.key == "spinetwin.heatmap_size":
        q.value = str(p.heatmap_size * 2)
onnx.save(m, os.path.join(out, "wrong-heatmap-size.onnx"))
m = onnx.load(good)
del m.metadata_props[:]
onnx.save(m, os.path.join(out, "no-contract.onnx"))
for name, dims in [
    ("input-224.onnx", [1, 1, 224, 224]),
    ("input-3-channels.onnx", [1, 3, 480, 640]),
    ("input-dynamic.onnx", ["batch", 1, "height", "width"]),
]:
    m = onnx.load(good)
    for d, v in zip(m.graph.input[0].type.tensor_type.shape.dim, dims):
        if isinstance(v, str):
            d.dim_param = v
        else:
            d.dim_value = v
    onnx.save(m, os.path.join(out, name))
print("fixtures written to", out)
