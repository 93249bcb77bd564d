"""Localizer latency side by side in one run: the Rust core (tract, through
``spinetwin localize``) and onnxruntime (Python) on the same ONNX file and frames.

``python -m spinetwin_train.bench --model M.onnx --data DIR --spinetwin target/release/spinetwin``
"""

import argparse
import json
import os
import subprocess
import tempfile
import time

import numpy as np

from . import data as ds


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--spinetwin", required=True, help="the spinetwin binary")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--threads", type=int, default=1, help="onnxruntime intra-op threads")
    a = ap.parse_args(argv)
    import onnxruntime as ort

    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "rust.json")
        subprocess.run(
            [a.spinetwin, "localize", "--model", a.model, "--data", a.data,
             "--limit", str(a.frames), "--json", out],
            check=True, stdout=subprocess.DEVNULL,
        )
        with open(out, encoding="utf-8") as f:
            rust = json.load(f)
    labels = ds.read_labels(a.data)[: a.frames]
    raw = [ds.load_png(os.path.join(a.data, r["frame"])) for r in labels]
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = a.threads
    sess = ort.InferenceSession(a.model, opts, providers=["CPUExecutionProvider"])
    from .targets import peak

    times = []
    for f in raw:
        t = time.perf_counter()
        x = (f.astype(np.float32) / 255.0)[None, None]
        h, _ = sess.run(["heatmap", "region_logits"], {"frame": x})
        peak(h[0, 0])
        times.append((time.perf_counter() - t) * 1e3)
    times.sort()
    ort_med = float(np.median(times))
    print(f"localizer latency per frame, {len(raw)} frames of {a.data} (synthetic), this machine:")
    print(f"  {'runtime':<34} {'median ms':>10} {'p90 ms':>8}")
    print(f"  {'tract (spinetwin core, 1 thread)':<34} {rust['latency_median_ms']:>10.2f} {rust['latency_p90_ms']:>8.2f}")
    print(f"  {'onnxruntime ' + str(a.threads) + ' thread(s) (Python)':<34} {ort_med:>10.2f} {times[int(0.9 * (len(times) - 1))]:>8.2f}")
    print(f"  ratio tract / onnxruntime (median): {rust['latency_median_ms'] / ort_med:.2f}")


if __name__ == "__main__":
    main()
