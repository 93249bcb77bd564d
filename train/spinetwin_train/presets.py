"""Model presets: the paper's ResNet18 network and the CPU-trainable one we ship."""

from dataclasses import dataclass


@dataclass(frozen=True)
class Preset:
    """What a preset fixes: network input and heatmap sizes, widths and training."""

    name: str
    input_size: int  # square network input (px), the frame is resized to it
    widths: tuple  # channels of the four residual stages
    deconv_filters: int  # filters of each of the three deconvolution layers
    sigma: float  # target Gaussian's standard deviation (heatmap px)
    lr: float = 1e-4
    batch: int = 12
    ce_weight_c: float = 1500.0  # loss = CE + C * MSE
    epochs: int = 30

    @property
    def heatmap_size(self) -> int:
        """Heatmap side: stride 32 backbone, three stride-2 deconvolutions."""
        return self.input_size // 4


PRESETS = {
    # Victorova et al.: ResNet18 at 224x224, three 256-filter 4x4 stride-2 deconvolutions,
    # 56x56 heatmap, Adam lr 1e-4, batch 12, loss CE + 1500 MSE.
    "paper": Preset("paper", 224, (64, 128, 256, 512), 256, 2.0),
    # The shipped model: the same architecture at a quarter of the width and 128x128, so
    # it trains on two CPU cores and runs in a few milliseconds. Adam at a higher rate
    # (the small network trains from scratch, not from ImageNet weights).
    "cpu": Preset("cpu", 128, (16, 32, 64, 128), 32, 1.0, lr=1e-3, batch=32, epochs=12),
    # For the tests: tiny and quick.
    "tiny": Preset("tiny", 64, (4, 8, 8, 8), 8, 1.0, lr=3e-3, batch=8, epochs=1),
}
