"""Heatmap targets and the coordinate maps between frame, network input and heatmap
(pixel centres aligned: a pixel's centre is at index + 0.5)."""

import numpy as np
import torch

from . import FRAME_H, FRAME_W


def frame_to_input(xy_px: np.ndarray, size: int) -> np.ndarray:
    """640x480 px -> network input px."""
    out = np.empty_like(xy_px, dtype=np.float64)
    out[..., 0] = (xy_px[..., 0] + 0.5) * size / FRAME_W - 0.5
    out[..., 1] = (xy_px[..., 1] + 0.5) * size / FRAME_H - 0.5
    return out


def input_to_heatmap(xy: np.ndarray, stride: int = 4) -> np.ndarray:
    """Network input px -> heatmap px."""
    return (xy + 0.5) / stride - 0.5


def heatmap_to_frame(hxy: np.ndarray, heat: int) -> np.ndarray:
    """Heatmap px (side `heat`) -> 640x480 px."""
    out = np.empty_like(hxy, dtype=np.float64)
    out[..., 0] = (hxy[..., 0] + 0.5) * FRAME_W / heat - 0.5
    out[..., 1] = (hxy[..., 1] + 0.5) * FRAME_H / heat - 0.5
    return out


def gaussian_targets(hxy: torch.Tensor, visible: torch.Tensor, heat: int, sigma: float):
    """(N, 1, heat, heat) targets: a Gaussian of peak 1 at each visible label (heatmap
    px, sub-pixel), all zeros where nothing is visible."""
    g = torch.arange(heat, dtype=torch.float32)
    dx = g[None, None, :] - hxy[:, 0, None, None]
    dy = g[None, :, None] - hxy[:, 1, None, None]
    t = torch.exp(-(dx * dx + dy * dy) / (2.0 * sigma * sigma))
    return (t * visible[:, None, None].float())[:, None]


def peak(heatmap: np.ndarray):
    """Peak of one heatmap (H, W): (x, y) with sub-pixel refinement (a parabola through
    the peak and its neighbours on each axis) and the peak value."""
    h, w = heatmap.shape
    i = int(np.argmax(heatmap))
    py, px = divmod(i, w)
    value = float(heatmap[py, px])

    def refine(a, b, c):
        d = a - 2 * b + c
        return 0.0 if d >= 0 else float(np.clip(0.5 * (a - c) / d, -0.5, 0.5))

    x = px + (refine(heatmap[py, px - 1], value, heatmap[py, px + 1]) if 0 < px < w - 1 else 0.0)
    y = py + (refine(heatmap[py - 1, px], value, heatmap[py + 1, px]) if 0 < py < h - 1 else 0.0)
    return x, y, value
