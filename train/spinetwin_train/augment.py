"""Augmentation on network inputs: small rotations, lateral shifts and horizontal flips,
with the labels moved alike (a horizontal flip mirrors the label)."""

import math

import numpy as np
import torch
import torch.nn.functional as F


def augment(x: torch.Tensor, xy: torch.Tensor, visible: torch.Tensor, rng: np.random.Generator,
            max_rot_deg: float = 10.0, max_shift: float = 0.3, flip: bool = True):
    """x (N, 1, S, S), xy (N, 2) labels in input px, visible (N,). Returns the augmented
    batch, labels and visibility (a label moved out of the image is not visible)."""
    n, _, s, _ = x.shape
    ang = np.deg2rad(rng.uniform(-max_rot_deg, max_rot_deg, n))
    shift = rng.uniform(-max_shift, max_shift, n)  # normalised units (2 = full width)
    sx = np.where(rng.random(n) < 0.5, -1.0, 1.0) if flip else np.ones(n)
    # Output normalised coords -> input normalised coords: in = R(ang) * diag(sx, 1) * out + t.
    theta = np.zeros((n, 2, 3))
    c, si = np.cos(ang), np.sin(ang)
    theta[:, 0, 0], theta[:, 0, 1] = c * sx, -si
    theta[:, 1, 0], theta[:, 1, 1] = si * sx, c
    theta[:, 0, 2] = shift
    th = torch.tensor(theta, dtype=torch.float32)
    grid = F.affine_grid(th, list(x.shape), align_corners=False)
    out = F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    # Labels: out = A^-1 (in - t).
    norm = (2.0 * xy.numpy() + 1.0) / s - 1.0
    a = theta[:, :, :2]
    rel = norm - theta[:, :, 2]
    moved = np.einsum("nij,nj->ni", np.linalg.inv(a), rel)
    new_xy = ((moved + 1.0) * s - 1.0) / 2.0
    inside = np.all((new_xy > -0.5) & (new_xy < s - 0.5), axis=1)
    vis = visible.numpy() & inside
    new_xy = np.where(vis[:, None], new_xy, 0.0)
    return out, torch.tensor(new_xy, dtype=torch.float32), torch.tensor(vis)


def flip_label(x_px: float, width: int) -> float:
    """A label's column after a horizontal flip of an image `width` pixels wide."""
    return width - 1 - x_px


__all__ = ["augment", "flip_label", "math"]
