"""The dataset layout ``spinetwin dataset`` writes, loaded for training.

``labels.jsonl`` holds one JSON object a frame: ``frame`` (PNG path relative to the
folder), ``x_px``/``y_px`` (spinous-process tip, or null), ``visible``, ``region``
(``sacrum``, ``lumbar``, ``thoracic`` or ``gap``), ``scenario`` (the patient) and more.
Real labelled data in the same layout loads the same way.
"""

import json
import os
from dataclasses import dataclass

import numpy as np
from PIL import Image

from . import FRAME_H, FRAME_W, REGIONS
from .model import preprocess


class DatasetError(Exception):
    """A dataset folder or one of its lines is not as ``spinetwin dataset`` writes it."""


@dataclass
class Frames:
    """Frames of one or more dataset folders, preprocessed for the network."""

    inputs: np.ndarray  # (N, S, S) float16 network inputs in [0, 1]
    xy_px: np.ndarray  # (N, 2) label in 640x480 px (nan where not visible)
    visible: np.ndarray  # (N,) bool
    region: np.ndarray  # (N,) int index into REGIONS
    patient: list  # (N,) patient (scenario) names

    def __len__(self):
        return len(self.visible)

    def subset(self, mask: np.ndarray) -> "Frames":
        """The frames where `mask` holds."""
        idx = np.nonzero(mask)[0]
        return Frames(
            self.inputs[idx],
            self.xy_px[idx],
            self.visible[idx],
            self.region[idx],
            [self.patient[i] for i in idx],
        )

    def patients(self) -> list:
        """Patient names, in order of first appearance."""
        return list(dict.fromkeys(self.patient))


def read_labels(folder: str) -> list:
    """Parse ``labels.jsonl``; a bad line is an error naming the file and line."""
    path = os.path.join(folder, "labels.jsonl")
    if not os.path.exists(path):
        raise DatasetError(f"{path}: not found (run `spinetwin dataset --out {folder}`)")
    out = []
    with open(path, encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError as e:
                raise DatasetError(f"{path}:{n}: not JSON: {e}") from e
            for key in ("frame", "visible", "region", "scenario"):
                if key not in rec:
                    raise DatasetError(f"{path}:{n}: missing `{key}`")
            if rec["region"] not in REGIONS:
                raise DatasetError(
                    f"{path}:{n}: region `{rec['region']}` is not one of {', '.join(REGIONS)}"
                )
            if rec["visible"] and (rec.get("x_px") is None or rec.get("y_px") is None):
                raise DatasetError(f"{path}:{n}: visible but `x_px`/`y_px` missing")
            out.append(rec)
    return out


def load_png(path: str) -> np.ndarray:
    """One 640x480 8-bit grey frame."""
    with Image.open(path) as im:
        a = np.asarray(im.convert("L"))
    if a.shape != (FRAME_H, FRAME_W):
        raise DatasetError(f"{path}: {a.shape[1]}x{a.shape[0]}, expected {FRAME_W}x{FRAME_H}")
    return a


def load(folder: str, size: int, cache: bool = True) -> Frames:
    """Load a dataset folder at network input `size`, caching the preprocessed inputs
    in ``cache_<size>.npy`` beside the labels."""
    labels = read_labels(folder)
    cache_path = os.path.join(folder, f"cache_{size}.npy")
    inputs = None
    if cache and os.path.exists(cache_path):
        inputs = np.load(cache_path)
        if inputs.shape[0] != len(labels):
            inputs = None
    if inputs is None:
        inputs = np.zeros((len(labels), size, size), dtype=np.float16)
        chunk = 256
        for s in range(0, len(labels), chunk):
            raw = np.stack(
                [load_png(os.path.join(folder, r["frame"])) for r in labels[s : s + chunk]]
            )
            inputs[s : s + len(raw)] = preprocess(raw, size)
        if cache:
            np.save(cache_path, inputs)
    xy = np.array(
        [
            (r["x_px"], r["y_px"]) if r["visible"] else (np.nan, np.nan)
            for r in labels
        ],
        dtype=np.float64,
    )
    return Frames(
        inputs,
        xy,
        np.array([bool(r["visible"]) for r in labels]),
        np.array([REGIONS.index(r["region"]) for r in labels], dtype=np.int64),
        [r["scenario"] for r in labels],
    )


def load_many(folders, size: int, cache: bool = True) -> Frames:
    """Several folders concatenated."""
    parts = [load(f, size, cache) for f in folders]
    return Frames(
        np.concatenate([p.inputs for p in parts]),
        np.concatenate([p.xy_px for p in parts]),
        np.concatenate([p.visible for p in parts]),
        np.concatenate([p.region for p in parts]),
        sum((p.patient for p in parts), []),
    )


def split_by_patient(frames: Frames, val_patients: list) -> tuple:
    """(train, validation): whole patients go to one side, never single frames."""
    is_val = np.array([p in set(val_patients) for p in frames.patient])
    return frames.subset(~is_val), frames.subset(is_val)
