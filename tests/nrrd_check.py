"""Reads a volume.nrrd written by `spinetwin scan --out` with pynrrd, an independent
reader, and checks that its geometry round-trips (run by .ci/run)."""
import sys

import nrrd
import numpy as np

data, header = nrrd.read(sys.argv[1])
assert header["space"] == "left-posterior-superior", header["space"]
directions = np.asarray(header["space directions"], dtype=float)
assert np.allclose(directions, [[0.5, 0, 0], [0, 0, 0.5], [0, -0.5, 0]]), directions
assert tuple(int(s) for s in header["sizes"]) == data.shape, (header["sizes"], data.shape)
assert data.dtype == np.uint8 and data.max() > 0
print(f"pynrrd read {sys.argv[1]}: shape {data.shape}, origin {list(header['space origin'])} mm, {float((data > 0).mean()):.2f} filled")
