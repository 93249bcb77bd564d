"""Localizer latency side by side in one run: the Rust core (tract, through
``spinetwin localize``) and onnxruntime (Python) on the same ONNX file and frames.

``python -m spinetwin_train.bench --model M.onnx --data DIR --spinetwin target/release/spinetwin``

The two alternate in rounds (this machine is shared and noisy); each figure is the
median over all rounds' frames. Three rows:

- tract in the core, frame in, heatmap out (its input path as the core reports it: the
  model's fixed resize applied sparsely in Rust, the network in tract);
- onnxruntime on the same file, frame in, heatmap out (the resize as the file says);
- onnxruntime on the network alone (the resize done outside the timing), to show what
  the sparse resize is worth to each runtime.
"""

import argparse
import json
import os
import subprocess
import tempfile
import time

import numpy as np
import onnx

from . import data as ds


def network_only(path: str):
    """The file's graph without its two leading resize products (input: the resized
    image), as bytes; None when the graph does not begin with them."""
    m = onnx.load(path)
    g = m.graph
    first = next((n for n in g.node if n.op_type == "MatMul" and n.input[1] == "frame"), None)
    if first is None:
        return None
    second = next((n for n in g.node if n.op_type == "MatMul" and n.input[0] == first.output[0]), None)
    if second is None:
        return None
    inits = {t.name: onnx.numpy_helper.to_array(t) for t in g.initializer}
    rh, rw_t = inits[first.input[0]], inits[second.input[1]]
    keep = [n for n in g.node if n is not first and n is not second]
    del g.node[:]
    g.node.extend(keep)
    del g.input[:]
    g.input.append(onnx.helper.make_tensor_value_info(
        second.output[0], onnx.TensorProto.FLOAT, [1, 1, rh.shape[0], rw_t.shape[1]]))
    return m.SerializeToString(), second.output[0], rh, rw_t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--spinetwin", required=True, help="the spinetwin binary")
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="onnxruntime intra-op threads")
    a = ap.parse_args(argv)
    import onnxruntime as ort

    from .targets import peak

    labels = ds.read_labels(a.data)[: a.frames]
    raw = [ds.load_png(os.path.join(a.data, r["frame"])) for r in labels]
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = a.threads
    whole = ort.InferenceSession(a.model, opts, providers=["CPUExecutionProvider"])
    cut = network_only(a.model)
    net = None
    if cut is not None:
        body, name, rh, rw_t = cut
        net = ort.InferenceSession(body, opts, providers=["CPUExecutionProvider"])
        resized = [(rh @ (f.astype(np.float32) / 255.0) @ rw_t)[None, None] for f in raw]
    tract, ort_whole, ort_net = [], [], []
    input_path = "?"
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "rust.json")
        for _ in range(a.rounds):
            subprocess.run(
                [a.spinetwin, "localize", "--model", a.model, "--data", a.data,
                 "--limit", str(a.frames), "--json", out],
                check=True, stdout=subprocess.DEVNULL,
            )
            with open(out, encoding="utf-8") as f:
                rust = json.load(f)
            tract.append(rust["latency_median_ms"])
            input_path = rust.get("input_path", input_path)
            for f in raw:
                t = time.perf_counter()
                x = (f.astype(np.float32) / 255.0)[None, None]
                h, _ = whole.run(["heatmap", "region_logits"], {"frame": x})
                peak(h[0, 0])
                ort_whole.append((time.perf_counter() - t) * 1e3)
            if net is not None:
                for x in resized:
                    t = time.perf_counter()
                    h, _ = net.run(["heatmap", "region_logits"], {name: x})
                    peak(h[0, 0])
                    ort_net.append((time.perf_counter() - t) * 1e3)
    t_med = float(np.median(tract))
    w_med = float(np.median(ort_whole))
    print(f"localizer latency per frame, {len(raw)} frames of {a.data} (synthetic) x {a.rounds} "
          f"rounds, one thread each, this machine:")
    print(f"  {'runtime':<58} {'median ms':>10}")
    print(f"  {'tract in the core, frame in (' + input_path + ')':<58} {t_med:>10.2f}"
          f"   (rounds: {', '.join(f'{v:.2f}' for v in tract)})")
    print(f"  {'onnxruntime, frame in (the file as it is)':<58} {w_med:>10.2f}")
    if ort_net:
        n_med = float(np.median(ort_net))
        print(f"  {'onnxruntime, network alone (resize outside the timing)':<58} {n_med:>10.2f}")
    print(f"  ratio tract / onnxruntime, same file, frame in: {t_med / w_med:.2f}")
    if ort_net:
        print(f"  ratio tract (frame in) / onnxruntime (network alone): {t_med / n_med:.2f}")


if __name__ == "__main__":
    main()
