"""MLP encoder for vector observations (users' own envs with a vector Box)."""

from __future__ import annotations

import math

import torch
import torch.nn as nn

from visnav.models.init import he_normal_
from visnav.models.registration import FEATURE_DIM, register_encoder


@register_encoder("mlp")
class MLPEncoder(nn.Module):
    """Two ReLU layers mapping a flat vector to the shared feature width."""

    def __init__(self, in_shape: tuple[int, ...], feature_dim: int = FEATURE_DIM, hidden: int = 256) -> None:
        """Args:
        in_shape: the vector's shape (flattened internally).
        feature_dim: output width.
        hidden: hidden width.
        """
        super().__init__()
        self.feature_dim = feature_dim
        self.net = nn.Sequential(
            nn.Flatten(),
            nn.Linear(math.prod(in_shape), hidden),
            nn.ReLU(),
            nn.Linear(hidden, feature_dim),
            nn.ReLU(),
        )
        he_normal_(self, bias=0.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, *in_shape) → (B, feature_dim)."""
        return self.net(x)
