"""How an observation space is split into one stacked image and one flat vector.

Which Box is an image follows the usual rule (Stable-Baselines3's, plus a size floor): a 3-D Box whose
two spatial axes have at least :data:`MIN_IMAGE_SIDE` pixels, or a 2-D uint8 Box of that size (a grey
image without a channel axis), goes to the image encoder; everything else (1-D vectors, float 2-D
tables such as a driving env's vehicles × features, small grids, higher-rank arrays) is flattened into
the vector. ``image_keys`` overrides the rule.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from gymnasium import spaces

from visnav.config import ConfigError

#: key used when the observation is a bare Box rather than a Dict
SINGLE_KEY = "obs"

#: visnav's keys come first, in this order, whatever order the Dict space keeps (Gymnasium sorts
#: the keys of a plain dict): the image stack is always RGB then depth, and the ONNX inputs are
#: ``rgb, depth, state, ...``.
CANONICAL_ORDER = ("rgb", "depth", "state", "route", "objects", "flow", "rgb_history", "depth_history")

#: a Box is taken as an image only when both spatial sides have at least this many pixels; below it
#: (e.g. a 7×7 symbolic grid) a convolutional encoder has nothing to slide over and an MLP does better
MIN_IMAGE_SIDE = 8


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
    vector ``state`` (8) (+ ``flow`` when enabled). Users' spaces: see :func:`is_image_box` (or
    ``image_keys``); images must share their height and width. ``shapes`` holds each key's Box shape
    (in ``keys`` order), which :meth:`problems` checks observations against.
    """

    images: tuple[ImageEntry, ...]
    vector_keys: tuple[str, ...]
    vector_dim: int
    image_hw: tuple[int, int] | None
    keys: tuple[str, ...]
    vector_sizes: tuple[int, ...] = ()
    shapes: tuple[tuple[int, ...], ...] = ()

    @property
    def image_shape(self) -> tuple[int, int, int] | None:
        """(C, H, W) of the stacked image, or ``None`` for a vector-only space."""
        if self.image_hw is None:
            return None
        return (sum(e.channels for e in self.images), *self.image_hw)

    @staticmethod
    def from_space(space: spaces.Space, scale_uint8: bool = True,
                   image_keys: tuple[str, ...] | list[str] | None = None) -> ObservationLayout:
        """Analyses a Box or Dict observation space.

        Args:
            space: the observation space.
            scale_uint8: divide uint8 images by 255 in :meth:`image`; pass ``False`` when someone
                upstream (SB3 with ``normalize_images=True``) already did.
            image_keys: the keys that are images (``"obs"`` for a bare Box), every other key being a
                vector; ``None`` decides per Box by :func:`is_image_box`.

        Raises:
            ConfigError: ``image_keys`` names a key the space lacks or a Box with neither 2 nor 3 axes.
            ValueError: the images differ in height and width.
            TypeError: an entry is not a Box.
        """
        entries = dict(space.spaces) if isinstance(space, spaces.Dict) else {SINGLE_KEY: space}
        entries = {k: entries[k] for k in ordered_keys(list(entries))}
        for key, sub in entries.items():
            if not isinstance(sub, spaces.Box):
                raise TypeError(f"observation entry {key!r} is {type(sub).__name__}; only Box is supported")
        if image_keys is not None:
            for key in image_keys:
                if key not in entries:
                    raise ConfigError(f"image_keys: {key!r} is not an observation key (keys: {', '.join(entries)})")
                if len(entries[key].shape) not in (2, 3):
                    raise ConfigError(f"image_keys: {key!r} has shape {entries[key].shape}; an image has 2 or 3 axes")
        images: list[ImageEntry] = []
        vector_keys: list[str] = []
        vector_sizes: list[int] = []
        image_hw: tuple[int, int] | None = None
        for key, sub in entries.items():
            is_image = is_image_box(sub) if image_keys is None else key in image_keys
            if is_image:
                channels_last = len(sub.shape) == 3 and _looks_channels_last(sub.shape)
                channels, hw = _channels_and_hw(sub.shape)
                if image_hw is not None and hw != image_hw:
                    raise ValueError(f"image {key!r} is {hw}, others are {image_hw}; sizes must match")
                image_hw = hw
                images.append(ImageEntry(key, channels, channels_last, scale_uint8 and sub.dtype == np.uint8))
            else:
                vector_keys.append(key)
                vector_sizes.append(math.prod(sub.shape))
        shapes = tuple(tuple(int(n) for n in sub.shape) for sub in entries.values())
        return ObservationLayout(tuple(images), tuple(vector_keys), sum(vector_sizes), image_hw, tuple(entries),
                                 tuple(vector_sizes), shapes)

    def problems(self, obs: Mapping[str, object], batched: bool = False) -> list[str]:
        """Why ``obs`` is not an input of this layout: its missing keys and its entries of another shape.

        Args:
            obs: one observation (a key → array mapping), or a batch of them with ``batched``.
            batched: each array has a leading batch axis, which is not compared.

        Returns:
            One phrase per problem (empty when ``obs`` fits); extra keys are no problem.
        """
        missing = [k for k in self.keys if k not in obs]
        found = [f"missing key{'s' if len(missing) > 1 else ''} {', '.join(map(repr, missing))}"] if missing else []
        for key, shape in zip(self.keys, self.shapes, strict=True):
            if key in obs:
                got = tuple(np.shape(obs[key]))[1 if batched else 0:]
                if got != shape:
                    found.append(f"{key!r} has shape {got} instead of {shape}")
        return found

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


def _channels_and_hw(shape: tuple[int, ...]) -> tuple[int, tuple[int, int]]:
    """(channels, (H, W)) of a 2-D (one channel) or 3-D image shape."""
    if len(shape) == 2:
        return 1, (int(shape[0]), int(shape[1]))
    if _looks_channels_last(shape):
        return int(shape[2]), (int(shape[0]), int(shape[1]))
    return int(shape[0]), (int(shape[1]), int(shape[2]))


def is_image_box(space: spaces.Box) -> bool:
    """Whether :meth:`ObservationLayout.from_space` takes ``space`` as an image when not told.

    A 3-D Box (channels first, or last when the last axis holds 1, 3 or 4 channels) or a 2-D uint8
    Box, with both spatial sides at least :data:`MIN_IMAGE_SIDE`. Float 2-D Boxes are tables (rows of
    features), not pictures, and are flattened, as Stable-Baselines3 does with every non-3-D Box.
    """
    if len(space.shape) == 3 or (len(space.shape) == 2 and space.dtype == np.uint8):
        return min(_channels_and_hw(space.shape)[1]) >= MIN_IMAGE_SIDE
    return False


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

