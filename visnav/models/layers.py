"""Building blocks of the residual-attention encoders (paper Figs 5 and 6)."""

from __future__ import annotations

import torch
import torch.nn as nn


def conv3x3(in_ch: int, out_ch: int, separable: bool, stride: int = 1) -> nn.Module:
    """A 3×3 convolution, or its depthwise-separable factorisation (depthwise 3×3 + pointwise 1×1)."""
    if separable:
        return SeparableConv2d(in_ch, out_ch, stride=stride)
    return nn.Conv2d(in_ch, out_ch, 3, stride=stride, padding=1)


class SeparableConv2d(nn.Module):
    """Depthwise 3×3 convolution followed by a pointwise 1×1 (MobileNet factorisation).

    Costs ``C·9 + C·C'`` multiply-adds per pixel instead of ``9·C·C'``. No activation between the
    two: the pair stands in for a single linear 3×3 convolution.
    """

    def __init__(self, in_ch: int, out_ch: int, stride: int = 1) -> None:
        super().__init__()
        self.depthwise = nn.Conv2d(in_ch, in_ch, 3, stride=stride, padding=1, groups=in_ch)
        self.pointwise = nn.Conv2d(in_ch, out_ch, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.pointwise(self.depthwise(x))


class Bottleneck(nn.Module):
    """The paper's ResBlock (Fig 5): 1×1→mid, ReLU, 3×3→mid, ReLU, 1×1→C, identity shortcut, ReLU.

    ``y = ReLU(x + F(x))``. The paper draws a ReLU after the last 1×1 too; it is left out so that
    the residual branch can also lower activations (the standard ResNet form, which keeps the
    trunk from growing monotonically without normalisation).
    """

    def __init__(self, channels: int, mid: int, separable: bool = False) -> None:
        """Args:
        channels: trunk width (256 in the paper).
        mid: bottleneck width (64 in the paper).
        separable: depthwise-separable 3×3 (the lightweight variant).
        """
        super().__init__()
        self.reduce = nn.Conv2d(channels, mid, 1)
        self.spatial = conv3x3(mid, mid, separable)
        self.expand = nn.Conv2d(mid, channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.reduce(x))
        h = torch.relu(self.spatial(h))
        return torch.relu(x + self.expand(h))


class ConvBranch(nn.Module):
    """The parallel 1×1 / 3×3 convolutions of Fig 6, fused by a final 1×1 back to the trunk width.

    ``out = W₁ₓ₁ · ReLU(conv1×1(x) + conv3×3(x))``: two receptive fields side by side, summed.
    """

    def __init__(self, channels: int, mid: int, separable: bool = False) -> None:
        super().__init__()
        self.point = nn.Conv2d(channels, mid, 1)
        self.context = conv3x3(channels, mid, separable)
        self.fuse = nn.Conv2d(mid, channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fuse(torch.relu(self.point(x) + self.context(x)))


class ChannelAttention(nn.Module):
    """Channel attention (CAM): re-weights channels from average- and max-pooled descriptors.

    The shared bottleneck MLP is made of 1×1 convolutions on (B, C, 1, 1) tensors, so no reshape
    enters the graph and structured pruning can follow the channels through it.
    """

    def __init__(self, channels: int, reduction: int = 8) -> None:
        super().__init__()
        hidden = max(4, channels // reduction)
        self.fc1 = nn.Conv2d(channels, hidden, 1)
        self.fc2 = nn.Conv2d(hidden, channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        avg = x.mean(dim=(2, 3), keepdim=True)
        peak = x.amax(dim=(2, 3), keepdim=True)
        weight = torch.sigmoid(self.fc2(torch.relu(self.fc1(avg))) + self.fc2(torch.relu(self.fc1(peak))))
        return x * weight


class SpatialAttention(nn.Module):
    """Spatial attention (SAM): one gate per pixel from the channel-wise mean and max.

    Its output has the input's channels whatever their number: the gate broadcasts a 1-channel
    map over all of them. Torch-Pruning's tracer cannot see that and couples the trunk channels
    to the 1-channel map, which makes the whole residual trunk unprunable; see
    :mod:`visnav.models.pruning` for the pass-through pruner that tells it the truth.
    """

    def __init__(self, kernel_size: int = 7) -> None:
        super().__init__()
        self.conv = nn.Conv2d(2, 1, kernel_size, padding=kernel_size // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pooled = torch.cat([x.mean(dim=1, keepdim=True), x.amax(dim=1, keepdim=True)], dim=1)
        return x * torch.sigmoid(self.conv(pooled))


class AttentionUnit(nn.Module):
    """The channel-then-spatial attention unit of Fig 6, placed after every group of ResBlocks.

    Level 1: conv branch → CAM re-weights its output → fused with the input (residual sum).
    Level 2: conv branch → SAM re-weights its output → fused (residual sum).
    Output: a final 1×1 / 3×3 / 1×1 conv branch, residual, ReLU. The residual fusions keep the
    unit's output in the trunk's channel space (so the trunk stays one prunable channel group).
    """

    def __init__(
        self, channels: int, mid: int, separable: bool = False, reduction: int = 8, sam_kernel: int = 7
    ) -> None:
        super().__init__()
        self.branch_channel = ConvBranch(channels, mid, separable)
        self.channel_attention = ChannelAttention(channels, reduction)
        self.branch_spatial = ConvBranch(channels, mid, separable)
        self.spatial_attention = SpatialAttention(sam_kernel)
        self.branch_out = ConvBranch(channels, mid, separable)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.channel_attention(self.branch_channel(x))
        x = x + self.spatial_attention(self.branch_spatial(x))
        return torch.relu(x + self.branch_out(x))
