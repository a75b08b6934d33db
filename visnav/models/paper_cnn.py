"""The paper's CNN (Fig 1): three stride-2 convolutions, two 2×2 max-pools, dense 256."""

from __future__ import annotations

import torch
import torch.nn as nn

from visnav.models.init import he_normal_
from visnav.models.registration import FEATURE_DIM, register_encoder


@register_encoder("paper_cnn")
class PaperCNN(nn.Module):
    """conv 5×5/16 s2 → pool 2×2 → conv 3×3/32 s2 → pool 2×2 → conv 3×3/64 s2 → dense 256.

    The paper lists two max-pools but not where they sit; here each follows one of the first two
    convolutions (after its ReLU), so the last convolution still sees a map large enough for a
    3×3 kernel. "Same" padding (k // 2) everywhere. At 64×64: 32 → 16 → 8 → 4 → 2, so the
    dense layer sees 64·2·2 = 256 values; at 128×128 64·4·4; at 160×120 64·5·4.
    """

    def __init__(self, in_shape: tuple[int, int, int], feature_dim: int = FEATURE_DIM) -> None:
        """Args:
        in_shape: (C, H, W) of the stacked RGB-D input.
        feature_dim: output width (256 in the paper).
        """
        super().__init__()
        channels = in_shape[0]
        self.feature_dim = feature_dim
        self.conv1 = nn.Conv2d(channels, 16, 5, stride=2, padding=2)
        self.pool1 = nn.MaxPool2d(2)
        self.conv2 = nn.Conv2d(16, 32, 3, stride=2, padding=1)
        self.pool2 = nn.MaxPool2d(2)
        self.conv3 = nn.Conv2d(32, 64, 3, stride=2, padding=1)
        self.features = nn.Sequential(
            self.conv1, nn.ReLU(), self.pool1, self.conv2, nn.ReLU(), self.pool2, self.conv3, nn.ReLU()
        )
        with torch.no_grad():
            flat = self.features(torch.zeros(1, *in_shape)).numel()
        if flat == 0:
            raise ValueError(f"input {in_shape} too small for paper_cnn")
        self.dense = nn.Linear(flat, feature_dim)
        he_normal_(self, bias=0.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) in [0, 1] → (B, feature_dim)."""
        return torch.relu(self.dense(torch.flatten(self.features(x), 1)))
