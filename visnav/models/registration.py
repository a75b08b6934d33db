"""The table of named encoders and the decorator that fills it.

Encoder modules register themselves here; :mod:`visnav.models.registry` imports them and builds
encoders by name. Keeping the table in its own module lets the encoders and the registry import it
without importing each other.
"""

from __future__ import annotations

from collections.abc import Callable

import torch.nn as nn

#: every encoder maps a (B, C, H, W) float tensor in [0, 1] to a (B, FEATURE_DIM) feature.
FEATURE_DIM = 256

EncoderFactory = Callable[..., nn.Module]
ENCODERS: dict[str, EncoderFactory] = {}


def register_encoder(name: str) -> Callable[[EncoderFactory], EncoderFactory]:
    """Class/function decorator registering an encoder factory under ``name``.

    The factory is called as ``factory(in_shape=(C, H, W), feature_dim=..., **kwargs)``.

    Raises:
        ValueError: ``name`` is already registered.
    """

    def decorator(factory: EncoderFactory) -> EncoderFactory:
        if name in ENCODERS:
            raise ValueError(f"encoder {name!r} is already registered")
        ENCODERS[name] = factory
        return factory

    return decorator
