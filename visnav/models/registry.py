"""Encoder registry: image encoders are built by name from an observation space or a shape."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch.nn as nn
from gymnasium import spaces

#: every encoder maps a (B, C, H, W) float tensor in [0, 1] to a (B, FEATURE_DIM) feature.
FEATURE_DIM = 256

EncoderFactory = Callable[..., nn.Module]
_ENCODERS: dict[str, EncoderFactory] = {}


def register_encoder(name: str) -> Callable[[EncoderFactory], EncoderFactory]:
    """Class/function decorator registering an encoder factory under ``name``.

    The factory is called as ``factory(in_shape=(C, H, W), feature_dim=..., **kwargs)``.
    """

    def decorator(factory: EncoderFactory) -> EncoderFactory:
        if name in _ENCODERS:
            raise ValueError(f"encoder {name!r} is already registered")
        _ENCODERS[name] = factory
        return factory

    return decorator


def available_encoders() -> list[str]:
    """Names of the registered encoders."""
    _ensure_builtin_encoders()
    return sorted(_ENCODERS)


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
    from visnav.models.obs_layout import ObservationLayout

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
    _ensure_builtin_encoders()
    if name not in _ENCODERS:
        raise KeyError(f"unknown encoder {name!r}; available: {sorted(_ENCODERS)}")
    if name == "mlp":
        shape = space_or_shape if isinstance(space_or_shape, tuple) else space_or_shape.shape
        return _ENCODERS[name](in_shape=tuple(shape), **kwargs)
    return _ENCODERS[name](in_shape=image_shape_of(space_or_shape), **kwargs)


def _ensure_builtin_encoders() -> None:
    # Imported lazily so that the registry module has no import cycle with the encoders.
    import visnav.models.mlp  # noqa: F401
    import visnav.models.paper_cnn  # noqa: F401
    import visnav.models.res_attn  # noqa: F401
    import visnav.models.transformer  # noqa: F401
