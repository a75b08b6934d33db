"""How an observation space is split into one stacked image and one flat vector."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from gymnasium import spaces

#: key used when the observation is a bare Box rather than a Dict
SINGLE_KEY = "obs"

#: visnav's keys come first, in this order, whatever order the Dict space keeps (Gymnasium sorts
#: the keys of a plain dict): the image stack is always RGB then depth, and the ONNX inputs are
#: ``rgb, depth, state, ...``.
CANONICAL_ORDER = ("rgb", "depth", "state", "route", "objects", "flow", "rgb_history", "depth_history")


def ordered_keys(keys: list[str]) -> list[str]:
    """``keys`` with visnav's known keys first (canonical order), the rest in their given order."""
    known = [k for k in CANONICAL_ORDER if k in keys]
    return known + [k for k in keys if k not in CANONICAL_ORDER]


@dataclass(frozen=True)
class ImageEntry:
    """One image entry: its key, channel layout and whether uint8 values need scaling."""

    key: str
    channels: int
    channels_last: bool
    scale_uint8: bool


@dataclass(frozen=True)
class ObservationLayout:
    """Which keys are images (stacked along channels, in space order) and which are vectors.

    Visnav's Dict gives images ``rgb`` (3) + ``depth`` (1) → a 4-channel RGB-D tensor, and the
    vector ``state`` (8) (+ ``flow`` when enabled). Users' spaces: a 3-D (or 2-D) Box is an image,
    a 1-D Box a vector; images must share their height and width.
    """

    images: tuple[ImageEntry, ...]
    vector_keys: tuple[str, ...]
    vector_dim: int
    image_hw: tuple[int, int] | None
    keys: tuple[str, ...]
    vector_sizes: tuple[int, ...] = ()

    @property
    def image_shape(self) -> tuple[int, int, int] | None:
        """(C, H, W) of the stacked image, or ``None`` for a vector-only space."""
        if self.image_hw is None:
            return None
        return (sum(e.channels for e in self.images), *self.image_hw)

    @staticmethod
    def from_space(space: spaces.Space, scale_uint8: bool = True) -> ObservationLayout:
        """Analyses a Box or Dict observation space.

        Args:
            space: the observation space.
            scale_uint8: divide uint8 images by 255 in :meth:`image`; pass ``False`` when someone
                upstream (SB3 with ``normalize_images=True``) already did.
        """
        entries = dict(space.spaces) if isinstance(space, spaces.Dict) else {SINGLE_KEY: space}
        entries = {k: entries[k] for k in ordered_keys(list(entries))}
        images: list[ImageEntry] = []
        vector_keys: list[str] = []
        vector_dim = 0
        vector_sizes: list[int] = []
        image_hw: tuple[int, int] | None = None
        for key, sub in entries.items():
            if not isinstance(sub, spaces.Box):
                raise TypeError(f"observation entry {key!r} is {type(sub).__name__}; only Box is supported")
            if len(sub.shape) in (2, 3):
                channels_last = len(sub.shape) == 3 and _looks_channels_last(sub.shape)
                if len(sub.shape) == 2:
                    channels, hw = 1, sub.shape
                elif channels_last:
                    channels, hw = sub.shape[2], sub.shape[:2]
                else:
                    channels, hw = sub.shape[0], sub.shape[1:]
                if image_hw is not None and tuple(hw) != image_hw:
                    raise ValueError(f"image {key!r} is {hw}, others are {image_hw}; sizes must match")
                image_hw = tuple(int(s) for s in hw)
                images.append(ImageEntry(key, int(channels), channels_last, scale_uint8 and sub.dtype == np.uint8))
            else:
                vector_keys.append(key)
                vector_dim += math.prod(sub.shape)
                vector_sizes.append(math.prod(sub.shape))
        return ObservationLayout(
            tuple(images), tuple(vector_keys), vector_dim, image_hw, tuple(entries), tuple(vector_sizes)
        )

    def image(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """The (B, C, H, W) float image stack of a batched observation."""
        parts = []
        for entry in self.images:
            x = obs[entry.key]
            if x.dim() == 3 and entry.channels == 1 and not entry.channels_last:
                x = x.unsqueeze(1)  # a 2-D (H, W) space
            elif entry.channels_last:
                x = x.permute(0, 3, 1, 2)
            x = x.float()
            if entry.scale_uint8:
                x = x * (1.0 / 255.0)
            parts.append(x)
        return parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)

    def vector(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """The (B, vector_dim) float vector of a batched observation."""
        parts = [torch.flatten(obs[k].float(), 1) for k in self.vector_keys]
        return parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)


def _looks_channels_last(shape: tuple[int, ...]) -> bool:
    # (H, W, C) with a small channel count and a larger leading axis; visnav uses (C, H, W).
    return shape[-1] in (1, 3, 4) and shape[0] > 4


def as_obs_dict(obs: Mapping[str, torch.Tensor] | torch.Tensor) -> Mapping[str, torch.Tensor]:
    """Wraps a bare tensor observation into the single-key dict the layout expects."""
    return obs if isinstance(obs, Mapping) else {SINGLE_KEY: obs}


def encode_observation(layout: ObservationLayout, encoder: torch.nn.Module,
                       obs: Mapping[str, torch.Tensor] | torch.Tensor) -> torch.Tensor:
    """The fused (B, F) feature of a batched observation: the encoder's output on the image
    channels concatenated with the vector keys (or the encoder on the vector alone when the
    observation has no image)."""
    obs = as_obs_dict(obs)
    if layout.image_shape is None:
        return encoder(layout.vector(obs))
    visual = encoder(layout.image(obs))
    if not layout.vector_keys:
        return visual
    return torch.cat([visual, layout.vector(obs)], dim=1)

