"""``transformer``: patch embedding + multi-head self-attention (the "Transformer-DRL" comparison)."""

from __future__ import annotations

import math

import torch
import torch.nn as nn

from visnav.models.init import he_normal_
from visnav.models.registration import FEATURE_DIM, register_encoder


class SelfAttention(nn.Module):
    """Multi-head self-attention written with plain matmuls (exports to any ONNX opset)."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"dim {dim} not divisible by heads {heads}")
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        head_dim = d // self.heads
        qkv = self.qkv(x).reshape(b, n, 3, self.heads, head_dim).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]
        attn = torch.softmax(q @ k.transpose(-2, -1) * (1.0 / math.sqrt(head_dim)), dim=-1)
        return self.proj((attn @ v).transpose(1, 2).reshape(b, n, d))


class TransformerBlock(nn.Module):
    """Pre-norm block: x + MHSA(LN(x)), then x + MLP(LN(x)). LayerNorm, not BatchNorm."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim)
        self.attn = SelfAttention(dim, heads)
        self.norm2 = nn.LayerNorm(dim)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.norm1(x))
        return x + self.mlp(self.norm2(x))


@register_encoder("transformer")
class TransformerEncoder(nn.Module):
    """Non-overlapping patch embedding (conv k=s=patch), learned positions, blocks, mean-pool.

    Attributes:
        tokens: number of patches (64 at 64×64 with 8-pixel patches).
    """

    def __init__(
        self,
        in_shape: tuple[int, int, int],
        feature_dim: int = FEATURE_DIM,
        patch: int = 8,
        depth: int = 2,
        heads: int = 8,
        mlp_ratio: float = 2.0,
    ) -> None:
        """Args:
        in_shape: (C, H, W) input.
        feature_dim: token width and output width (256, with 8 heads of 32).
        patch: patch size in pixels.
        depth: number of transformer blocks.
        heads: attention heads.
        mlp_ratio: MLP hidden width / token width.
        """
        super().__init__()
        channels, height, width = in_shape
        self.feature_dim = feature_dim
        self.embed = nn.Conv2d(channels, feature_dim, patch, stride=patch)
        self.tokens = (height // patch) * (width // patch)
        if self.tokens == 0:
            raise ValueError(f"input {in_shape} smaller than one {patch}-pixel patch")
        self.position = nn.Parameter(torch.zeros(1, self.tokens, feature_dim))
        self.blocks = nn.Sequential(*[TransformerBlock(feature_dim, heads, mlp_ratio) for _ in range(depth)])
        self.norm = nn.LayerNorm(feature_dim)
        he_normal_(self.embed, bias=0.0)
        nn.init.trunc_normal_(self.position, std=0.02)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) in [0, 1] → (B, feature_dim)."""
        tokens = torch.flatten(self.embed(x), 2).transpose(1, 2) + self.position
        return self.norm(self.blocks(tokens).mean(dim=1))
