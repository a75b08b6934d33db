"""Residual-attention encoders: ``res_attn`` (the paper's widths), ``res_attn_lite`` (deployable), and the
ablation's halves of ``res_attn_lite``: ``res_noattn`` (ResBlocks without the attention units, the
"+ResBlock" row) and ``res_attnonly`` (attention units without the ResBlocks, the "+attention" row)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn

from visnav.models.init import he_normal_
from visnav.models.layers import AttentionUnit, Bottleneck, ConvBranch, conv3x3
from visnav.models.registration import FEATURE_DIM, register_encoder


@dataclass(frozen=True)
class ResAttnConfig:
    """Widths and depth of a residual-attention encoder.

    Attributes:
        stem_channels: output channels of the stem's stride-2 stages; the last one must equal
            ``trunk_channels``. Three stages: 64×64 → 8×8 trunk.
        trunk_channels: width of the residual trunk (256 in the paper).
        bottleneck_channels: ResBlock bottleneck width (64 in the paper).
        groups: number of (three ResBlocks + attention unit) groups.
        blocks_per_group: ResBlocks per group (three in the paper; 0 = attention units only, for the
            ablation).
        separable: depthwise-separable 3×3 convolutions everywhere after the first conv.
        attention_reduction: channel-attention MLP reduction factor.
        sam_kernel: spatial-attention kernel size.
        pool_grid: the trunk output is average-pooled to this grid (rows, cols) before the dense
            layer, which keeps coarse left/centre/right layout (a global pool would lose it).
        residual_init_scale: the last conv of every residual branch starts at this fraction of
            its He-normal init, so that without normalisation layers the trunk starts close to
            identity and activations do not grow with depth.
        attention: follow every group of ResBlocks with an attention unit (False: ResBlocks only,
            for the ablation).
    """

    stem_channels: tuple[int, ...] = (64, 128, 256)
    trunk_channels: int = 256
    bottleneck_channels: int = 64
    groups: int = 2
    blocks_per_group: int = 3
    separable: bool = False
    attention_reduction: int = 16
    sam_kernel: int = 7
    pool_grid: tuple[int, int] = (2, 2)
    residual_init_scale: float = 0.2
    attention: bool = True


PAPER_CONFIG = ResAttnConfig()
LITE_CONFIG = ResAttnConfig(
    stem_channels=(16, 32, 64),
    trunk_channels=64,
    bottleneck_channels=16,
    separable=True,
    attention_reduction=4,
    sam_kernel=5,
)


class ResAttnEncoder(nn.Module):
    """Stem (three stride-2 convs) → groups of ResBlocks each followed by an attention unit → dense."""

    def __init__(self, in_shape: tuple[int, int, int], config: ResAttnConfig, feature_dim: int = FEATURE_DIM):
        """Args:
        in_shape: (C, H, W) of the stacked RGB-D input.
        config: widths and depth.
        feature_dim: output width.
        """
        super().__init__()
        if config.stem_channels[-1] != config.trunk_channels:
            raise ValueError("the last stem stage must output trunk_channels")
        self.config = config
        self.feature_dim = feature_dim
        layers: list[nn.Module] = []
        prev = in_shape[0]
        for i, width in enumerate(config.stem_channels):
            # The first conv sees only 4 input channels: a dense 5×5 there is cheap and a
            # depthwise one would mix nothing, so only later stages are separable.
            if i == 0:
                layers.append(nn.Conv2d(prev, width, 5, stride=2, padding=2))
            else:
                layers.append(conv3x3(prev, width, config.separable, stride=2))
            layers.append(nn.ReLU())
            prev = width
        self.stem = nn.Sequential(*layers)
        trunk: list[nn.Module] = []
        for _ in range(config.groups):
            for _ in range(config.blocks_per_group):
                trunk.append(Bottleneck(config.trunk_channels, config.bottleneck_channels, config.separable))
            if not config.attention:
                continue
            trunk.append(
                AttentionUnit(
                    config.trunk_channels,
                    config.bottleneck_channels,
                    config.separable,
                    config.attention_reduction,
                    config.sam_kernel,
                )
            )
        self.trunk = nn.Sequential(*trunk)
        with torch.no_grad():
            _, _, h, w = self.trunk(self.stem(torch.zeros(1, *in_shape))).shape
        rows, cols = min(config.pool_grid[0], h), min(config.pool_grid[1], w)
        # A fixed-kernel average pool (not adaptive) so ONNX export works at any resolution;
        # when the map does not divide evenly the last rows/cols are dropped (documented).
        kernel = (h // rows, w // cols)
        self.pool = nn.AvgPool2d(kernel, stride=kernel)
        self.dense = nn.Linear(config.trunk_channels * rows * cols, feature_dim)
        he_normal_(self, bias=0.0)
        self._scale_residual_branches(config.residual_init_scale)

    def _scale_residual_branches(self, scale: float) -> None:
        with torch.no_grad():
            for m in self.modules():
                if isinstance(m, Bottleneck):
                    m.expand.weight.mul_(scale)
                elif isinstance(m, ConvBranch):
                    m.fuse.weight.mul_(scale)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) in [0, 1] → (B, feature_dim)."""
        h = self.pool(self.trunk(self.stem(x)))
        return torch.relu(self.dense(torch.flatten(h, 1)))


@register_encoder("res_attn")
def build_res_attn(in_shape: tuple[int, int, int], feature_dim: int = FEATURE_DIM, **overrides) -> ResAttnEncoder:
    """The paper's widths: trunk 256, bottleneck 64, standard 3×3 convolutions."""
    return ResAttnEncoder(in_shape, _with(PAPER_CONFIG, overrides), feature_dim)


@register_encoder("res_attn_lite")
def build_res_attn_lite(in_shape: tuple[int, int, int], feature_dim: int = FEATURE_DIM, **overrides) -> ResAttnEncoder:
    """The deployable variant: trunk 64, bottleneck 16, depthwise-separable 3×3 convolutions."""
    return ResAttnEncoder(in_shape, _with(LITE_CONFIG, overrides), feature_dim)


def _with(base: ResAttnConfig, overrides: dict) -> ResAttnConfig:
    from dataclasses import replace

    return replace(base, **overrides) if overrides else base


NOATTN_CONFIG = _with(LITE_CONFIG, {"attention": False})


@register_encoder("res_noattn")
def build_res_noattn(in_shape: tuple[int, int, int], feature_dim: int = FEATURE_DIM, **overrides) -> ResAttnEncoder:
    """``res_attn_lite``'s stem and ResBlocks without the attention units (the ablation's "+ResBlock")."""
    return ResAttnEncoder(in_shape, _with(NOATTN_CONFIG, overrides), feature_dim)


ATTNONLY_CONFIG = _with(LITE_CONFIG, {"blocks_per_group": 0})


@register_encoder("res_attnonly")
def build_res_attnonly(in_shape: tuple[int, int, int], feature_dim: int = FEATURE_DIM, **overrides) -> ResAttnEncoder:
    """``res_attn_lite``'s stem and attention units without the ResBlocks (the ablation's "+attention")."""
    return ResAttnEncoder(in_shape, _with(ATTNONLY_CONFIG, overrides), feature_dim)
