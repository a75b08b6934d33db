"""Encoder registry: image encoders are built by name from an observation space or a shape.

The built-in encoders register themselves when this module imports them; another encoder is added
with :func:`visnav.models.register_encoder` (the table lives in :mod:`visnav.models.registration`).
"""

from __future__ import annotations

from typing import Any

import torch.nn as nn
from gymnasium import spaces

from visnav.config import ConfigError

# importing the built-in encoder modules registers them (each applies register_encoder)
from visnav.models import mlp, paper_cnn, res_attn, transformer  # noqa: F401
from visnav.models.obs_layout import ObservationLayout
from visnav.models.registration import ENCODERS, FEATURE_DIM

#: the largest square side :func:`build_layout_encoder` tries when it looks for the smallest image an
#: encoder takes (an encoder that fails at this size too fails for another reason than the size)
_PROBE_SIDE = 256


def available_encoders() -> list[str]:
    """Names of the registered encoders."""
    return sorted(ENCODERS)


def image_shape_of(space_or_shape: spaces.Space | tuple[int, ...]) -> tuple[int, int, int]:
    """The (C, H, W) input an encoder gets for an observation space.

    A Dict space contributes all its image entries stacked along channels (visnav: rgb 3 +
    depth 1 = 4 channels); a 3-D Box is taken as channel-first unless its last axis is the
    obvious channel axis (1, 3 or 4 with a larger first axis).
    """
    if isinstance(space_or_shape, tuple):
        if len(space_or_shape) != 3:
            raise ValueError(f"image encoders need a (C, H, W) shape, got {space_or_shape}")
        return tuple(int(s) for s in space_or_shape)  # type: ignore[return-value]
    layout = ObservationLayout.from_space(space_or_shape)
    if layout.image_shape is None:
        raise ValueError("the observation space has no image entries")
    return layout.image_shape


def build_encoder(name: str, space_or_shape: spaces.Space | tuple[int, ...], **kwargs: Any) -> nn.Module:
    """Builds a registered encoder.

    Args:
        name: ``paper_cnn``, ``res_attn``, ``res_attn_lite``, ``transformer`` (image) or ``mlp``
            (vector; takes a 1-tuple shape).
        space_or_shape: an observation space or the input shape.
        **kwargs: encoder-specific options (``feature_dim`` and the encoder's config fields).

    Returns:
        The encoder module; its ``feature_dim`` attribute is the output width.
    """
    if name not in ENCODERS:
        raise KeyError(f"unknown encoder {name!r}; available: {sorted(ENCODERS)}")
    if name == "mlp":
        shape = space_or_shape if isinstance(space_or_shape, tuple) else space_or_shape.shape
        return ENCODERS[name](in_shape=tuple(shape), **kwargs)
    return ENCODERS[name](in_shape=image_shape_of(space_or_shape), **kwargs)



def build_layout_encoder(layout: ObservationLayout, encoder: str, feature_dim: int = FEATURE_DIM,
                         **kwargs: Any) -> nn.Module:
    """The encoder of an observation layout: ``encoder`` on its stacked image, or ``mlp`` on its vector
    when it has no image.

    Args:
        layout: the observation layout.
        encoder: registered image encoder name.
        feature_dim: output width.
        **kwargs: the image encoder's options.

    Raises:
        ConfigError: the image is smaller than ``encoder`` takes; the message names the image keys, their
            size and the smallest square size the encoder takes.
        KeyError: ``encoder`` is not registered.
    """
    if layout.image_shape is None:
        return build_encoder("mlp", (layout.vector_dim,), feature_dim=feature_dim)
    try:
        return build_encoder(encoder, layout.image_shape, feature_dim=feature_dim, **kwargs)
    except (RuntimeError, ValueError) as exc:
        channels, height, width = layout.image_shape
        side = _smallest_side(encoder, channels, min(height, width), feature_dim, kwargs)
        if side is None:  # not a matter of size
            raise
        keys = ", ".join(repr(e.key) for e in layout.images)
        raise ConfigError(f"encoder: the image {keys} is {height}×{width} pixels, too small for {encoder!r}, which "
                          f"takes {side}×{side} or more; use another encoder, or image_keys: [] to feed the "
                          f"observation to the MLP as a vector") from exc


def _smallest_side(encoder: str, channels: int, failed: int, feature_dim: int, kwargs: dict[str, Any]) -> int | None:
    """The smallest square side above ``failed`` at which ``encoder`` builds, or ``None`` if it fails at
    :data:`_PROBE_SIDE` too (bisection: an encoder that builds at one size builds at every larger one)."""

    def builds(side: int) -> bool:
        try:
            build_encoder(encoder, (channels, side, side), feature_dim=feature_dim, **kwargs)
        except (RuntimeError, ValueError):
            return False
        return True

    lo, hi = failed, _PROBE_SIDE
    if lo >= hi or not builds(hi):
        return None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if builds(mid) else (mid, hi)
    return hi
