"""The localizer network: a ResNet18-style backbone, three deconvolutions and a 1x1
convolution to a heatmap (Xiao et al.'s simple baseline, as the paper uses), plus a
region classification head on the pooled backbone features (mean and max, small MLP)."""

import numpy as np
import torch
from torch import nn

from . import FRAME_H, FRAME_W, REGIONS
from .presets import Preset


class BasicBlock(nn.Module):
    """ResNet basic block (two 3x3 convolutions with batch norm and a shortcut)."""

    def __init__(self, cin: int, cout: int, stride: int):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(
                nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout)
            )

    def forward(self, x):
        y = torch.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return torch.relu(y + (x if self.down is None else self.down(x)))


class LocalizerNet(nn.Module):
    """Network on the resized, single-channel input (N, 1, S, S) in [0, 1].

    Returns the heatmap (N, 1, S/4, S/4) and region logits (N, 4)."""

    def __init__(self, p: Preset):
        super().__init__()
        w = p.widths
        # ResNet18 layout: 7x7 stride-2 stem, max-pool, four stages of two blocks.
        self.stem = nn.Sequential(
            nn.Conv2d(1, w[0], 7, 2, 3, bias=False),
            nn.BatchNorm2d(w[0]),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2, 1),
        )
        layers = []
        cin = w[0]
        for i, c in enumerate(w):
            stride = 1 if i == 0 else 2
            layers += [BasicBlock(cin, c, stride), BasicBlock(c, c, 1)]
            cin = c
        self.backbone = nn.Sequential(*layers)
        deconv = []
        for _ in range(3):
            deconv += [
                nn.ConvTranspose2d(cin, p.deconv_filters, 4, 2, 1, bias=False),
                nn.BatchNorm2d(p.deconv_filters),
                nn.ReLU(inplace=True),
            ]
            cin = p.deconv_filters
        self.deconv = nn.Sequential(*deconv)
        self.final = nn.Conv2d(cin, 1, 1)
        # Region head: mean- and max-pooled backbone features through a small MLP (the
        # maximum keeps where the strongest echo is, which tells the regions apart).
        self.region = nn.Sequential(
            nn.Linear(2 * w[-1], 64), nn.ReLU(inplace=True), nn.Linear(64, len(REGIONS))
        )

    def forward(self, x):
        f = self.backbone(self.stem(x))
        heat = self.final(self.deconv(f))
        pooled = torch.cat([f.mean(dim=(2, 3)), f.amax(dim=(2, 3))], dim=1)
        logits = self.region(pooled)
        return heat, logits


def resize_matrix(n_out: int, n_in: int) -> np.ndarray:
    """Rows of triangle-filter (antialiased bilinear) weights that resample a signal of
    `n_in` samples to `n_out`, pixel centres aligned (as PIL's bilinear resize)."""
    scale = n_in / n_out
    support = max(scale, 1.0)
    m = np.zeros((n_out, n_in), dtype=np.float64)
    for i in range(n_out):
        centre = (i + 0.5) * scale
        j = np.arange(n_in)
        w = np.clip(1.0 - np.abs((j + 0.5 - centre) / support), 0.0, None)
        m[i] = w / w.sum()
    return m.astype(np.float32)


def preprocess(frames: np.ndarray, size: int) -> np.ndarray:
    """uint8 frames (N, 480, 640) -> float32 network inputs (N, size, size) in [0, 1],
    exactly as the exported model's first layers compute them."""
    rh = resize_matrix(size, FRAME_H)
    rw = resize_matrix(size, FRAME_W)
    x = frames.astype(np.float32) / 255.0
    return np.matmul(np.matmul(rh, x), rw.T).astype(np.float32)


class ExportedLocalizer(nn.Module):
    """What the ONNX file holds: frame (1, 1, 480, 640) float32 = pixel / 255 -> resize
    (fixed matrices) -> network -> heatmap and region logits."""

    def __init__(self, net: LocalizerNet, size: int):
        super().__init__()
        self.net = net
        self.register_buffer("rh", torch.from_numpy(resize_matrix(size, FRAME_H)))
        self.register_buffer("rw_t", torch.from_numpy(resize_matrix(size, FRAME_W).T.copy()))

    def forward(self, frame):
        x = torch.matmul(torch.matmul(self.rh, frame), self.rw_t)
        return self.net(x)


def imagenet_resnet18_keys(state: dict) -> dict:
    """Map a torchvision ``resnet18`` state dict (ImageNet weights the user has locally)
    onto :class:`LocalizerNet` (paper preset) names: the RGB stem is summed to one grey
    channel, ``fc`` is dropped (the heads train from scratch)."""
    out = {}
    for k, v in state.items():
        if k.startswith("fc."):
            continue
        if k == "conv1.weight":
            out["stem.0.weight"] = v.sum(dim=1, keepdim=True)
            continue
        if k.startswith("bn1."):
            out["stem.1." + k[4:]] = v
            continue
        if k.startswith("layer"):
            layer, block, rest = k[5:].split(".", 2)
            idx = (int(layer) - 1) * 2 + int(block)
            rest = rest.replace("downsample.", "down.")
            out[f"backbone.{idx}.{rest}"] = v
    return out
