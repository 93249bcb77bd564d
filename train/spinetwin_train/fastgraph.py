"""Rewrite an exported localizer into operators that CPU runtimes run fast, with the
same arithmetic (to float32 rounding) and the same contract.

Each 4x4 stride-2 padding-1 transposed convolution becomes a 3x3 convolution to four
times the channels followed by ``DepthToSpace`` (the sub-pixel form: output pixel
(2m+a, 2n+b) reads only input rows m-1..m+1 and columns n-1..n+1). tract runs a
transposed convolution as a matrix product and a generic scatter-add (1.5 ms of the
last 32x32 one alone), a convolution as one matrix product (0.3 ms).

The input resize (two products with fixed matrices) is left in the graph: the Rust core
recognises it and applies it sparsely itself (``localizer-onnx``), and onnxruntime runs
it as the file says.

``python -m spinetwin_train.fastgraph IN.onnx OUT.onnx`` rewrites a file (the metadata is
kept and ``spinetwin.graph`` = ``fast-v1`` added) and checks the two agree on random and
real-looking frames with onnxruntime.
"""

import argparse
import numpy as np
import onnx
from onnx import helper, numpy_helper

from . import FRAME_H, FRAME_W


def _const(graph, name, array):
    graph.initializer.append(numpy_helper.from_array(np.ascontiguousarray(array), name))
    return name


def _subpixel_weights(w: np.ndarray) -> np.ndarray:
    """(Cin, Cout, 4, 4) transposed-convolution weights (stride 2, padding 1) -> the 3x3
    convolution weights (4*Cout, Cin, 3, 3) whose output, through DepthToSpace(2, DCR),
    is the same. Output row 2m+a reads input row m-1+t of the 3x3 window with kernel row
    k: a=0: (t=0, k=3), (t=1, k=1); a=1: (t=1, k=2), (t=2, k=0)."""
    cin, cout = w.shape[:2]
    taps = {0: [(0, 3), (1, 1)], 1: [(1, 2), (2, 0)]}
    k = np.zeros((4 * cout, cin, 3, 3), dtype=w.dtype)
    for a in (0, 1):
        for b in (0, 1):
            block = (2 * a + b) * cout
            for th, kh in taps[a]:
                for tw, kw in taps[b]:
                    k[block:block + cout, :, th, tw] = w[:, :, kh, kw].T
    return k


def _rewrite_deconvs(model) -> int:
    g = model.graph
    inits = {t.name: t for t in g.initializer}
    count = 0
    nodes = []
    for n in g.node:
        attrs = {a.name: helper.get_attribute_value(a) for a in n.attribute}
        simple = (
            n.op_type == "ConvTranspose"
            and list(attrs.get("kernel_shape", [])) == [4, 4]
            and list(attrs.get("strides", [])) == [2, 2]
            and list(attrs.get("pads", [])) == [1, 1, 1, 1]
            and attrs.get("group", 1) == 1
            and list(attrs.get("dilations", [1, 1])) == [1, 1]
            and "output_padding" not in attrs
            and "output_shape" not in attrs
            and n.input[1] in inits
        )
        if not simple:
            nodes.append(n)
            continue
        w = numpy_helper.to_array(inits[n.input[1]])
        inputs = [n.input[0], _const(g, f"fast.subpixel{count}.w", _subpixel_weights(w))]
        if len(n.input) > 2 and n.input[2]:
            b = numpy_helper.to_array(inits[n.input[2]])
            inputs.append(_const(g, f"fast.subpixel{count}.b", np.tile(b, 4)))
        mid = f"fast.subpixel{count}.out"
        nodes.append(helper.make_node("Conv", inputs, [mid], kernel_shape=[3, 3], pads=[1, 1, 1, 1]))
        nodes.append(helper.make_node("DepthToSpace", [mid], [n.output[0]], blocksize=2, mode="DCR"))
        count += 1
    del g.node[:]
    g.node.extend(nodes)
    return count


def _drop_unused_initializers(model) -> None:
    g = model.graph
    used = {i for n in g.node for i in n.input}
    keep = [t for t in g.initializer if t.name in used]
    del g.initializer[:]
    g.initializer.extend(keep)
    keep_in = [i for i in g.input if i.name in used or i.name == "frame"]
    del g.input[:]
    g.input.extend(keep_in)


def make_fast(model) -> dict:
    """Rewrite `model` (an onnx ModelProto) in place; returns what was rewritten."""
    done = {"deconvolutions": _rewrite_deconvs(model)}
    _drop_unused_initializers(model)
    meta = {p.key: p for p in model.metadata_props}
    if "spinetwin.graph" in meta:
        meta["spinetwin.graph"].value = "fast-v1"
    else:
        p = model.metadata_props.add()
        p.key, p.value = "spinetwin.graph", "fast-v1"
    onnx.checker.check_model(model)
    return done


def max_difference(path_a: str, path_b: str, frames: np.ndarray) -> dict:
    """Largest absolute difference of the two files' outputs on `frames` (N,480,640)
    float32 in [0,1], and how many heatmap peaks moved."""
    import onnxruntime as ort

    sa = ort.InferenceSession(path_a, providers=["CPUExecutionProvider"])
    sb = ort.InferenceSession(path_b, providers=["CPUExecutionProvider"])
    dh = dl = 0.0
    moved = 0
    for f in frames:
        x = f[None, None].astype(np.float32)
        ha, la = sa.run(["heatmap", "region_logits"], {"frame": x})
        hb, lb = sb.run(["heatmap", "region_logits"], {"frame": x})
        dh = max(dh, float(np.abs(ha - hb).max()))
        dl = max(dl, float(np.abs(la - lb).max()))
        moved += int(np.argmax(ha) != np.argmax(hb))
    return {"heatmap": dh, "region_logits": dl, "peaks_moved": moved, "frames": len(frames)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("input")
    ap.add_argument("output")
    ap.add_argument("--data", help="a dataset folder whose first 50 frames are compared too")
    a = ap.parse_args(argv)
    m = onnx.load(a.input)
    done = make_fast(m)
    onnx.save(m, a.output)
    rng = np.random.default_rng(0)
    frames = rng.random((8, FRAME_H, FRAME_W), dtype=np.float32)
    if a.data:
        import os

        from . import data as ds

        real = [ds.load_png(os.path.join(a.data, r["frame"])) for r in ds.read_labels(a.data)[:50]]
        frames = np.concatenate([frames, np.stack(real).astype(np.float32) / 255.0])
    diff = max_difference(a.input, a.output, frames)
    print(f"rewrote {done}; outputs differ by at most {diff}")


if __name__ == "__main__":
    main()
