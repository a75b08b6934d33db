"""Stable-Baselines3 adapter: our encoders as a ``BaseFeaturesExtractor`` for PPO/SAC/DQN/..."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from visnav.models.obs_layout import ImageEntry, ObservationLayout, encode_observation
from visnav.models.registration import FEATURE_DIM
from visnav.models.registry import build_layout_encoder


class VisnavFeaturesExtractor(BaseFeaturesExtractor):
    """encoder(stacked images) ⊕ flat vectors, e.g. RGB-D → 256 ⊕ state 8 = 264 features.

    Usage::

        PPO("MultiInputPolicy", env, policy_kwargs=dict(
            features_extractor_class=VisnavFeaturesExtractor,
            features_extractor_kwargs=dict(encoder="res_attn_lite")))

    SB3 divides uint8 image spaces by 255 before the extractor when the policy's
    ``normalize_images`` is True (its default); pass the same flag here so that images are scaled
    exactly once.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        encoder: str = "res_attn_lite",
        feature_dim: int = FEATURE_DIM,
        normalize_images: bool = True,
        image_keys: tuple[str, ...] | list[str] | None = None,
        **encoder_kwargs: Any,
    ) -> None:
        """Args:
        observation_space: Dict of Boxes (visnav) or a single image/vector Box.
        encoder: registered encoder name.
        feature_dim: encoder output width.
        normalize_images: the SB3 policy's ``normalize_images`` flag.
        image_keys: the keys fed to the image encoder (``"obs"`` for a bare Box); ``None`` = by
            :func:`visnav.models.obs_layout.is_image_box`.
        **encoder_kwargs: encoder options.
        """
        layout = ObservationLayout.from_space(observation_space, scale_uint8=True, image_keys=image_keys)
        # An image SB3 already scaled must not be scaled again.
        subspaces = observation_space.spaces if isinstance(observation_space, spaces.Dict) else None
        fixed = []
        for entry in layout.images:
            sub = subspaces[entry.key] if subspaces is not None else observation_space
            sb3_scaled = normalize_images and is_image_space(sub)
            fixed.append(
                ImageEntry(entry.key, entry.channels, entry.channels_last, entry.scale_uint8 and not sb3_scaled)
            )
        layout = replace(layout, images=tuple(fixed))
        if layout.image_shape is None:
            total = feature_dim
        else:
            total = feature_dim + layout.vector_dim
        super().__init__(observation_space, features_dim=total)
        self.layout = layout
        self.encoder = build_layout_encoder(layout, encoder, feature_dim, **encoder_kwargs)

    def forward(self, observations: dict[str, torch.Tensor] | torch.Tensor) -> torch.Tensor:
        """(B, ...) observations → (B, features_dim)."""
        return encode_observation(self.layout, self.encoder, observations)
