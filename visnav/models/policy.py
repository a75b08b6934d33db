"""Actor-critic policy with a shared encoder (the paper's main architectural idea)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import torch
import torch.nn as nn
from gymnasium import spaces

from visnav.models.init import he_normal_, xavier_normal_
from visnav.models.obs_layout import ObservationLayout, encode_observation
from visnav.models.registration import FEATURE_DIM
from visnav.models.registry import build_layout_encoder


@dataclass(frozen=True)
class PolicyConfig:
    """Architecture of :class:`ActorCritic`.

    Attributes:
        encoder: registered image encoder name (vector-only spaces always use ``mlp``).
        encoder_kwargs: extra options for the encoder factory.
        feature_dim: encoder output width (256).
        actor_hidden: actor hidden widths (264 → 256 → 128 → n_actions in the paper).
        critic_hidden: critic hidden widths (its own head on the shared features).
        value_bounds: ``(lo, hi)`` squashes the value through ``lo + (hi - lo)·sigmoid``; the
            paper bounds it to [0, 100]. ``None`` = unbounded linear output.
        bias_init: initial bias of the actor and critic layers (0.1 in the paper).
    """

    encoder: str = "res_attn_lite"
    encoder_kwargs: Mapping[str, Any] = field(default_factory=dict)
    feature_dim: int = FEATURE_DIM
    actor_hidden: tuple[int, ...] = (256, 128)
    critic_hidden: tuple[int, ...] = (256, 128)
    value_bounds: tuple[float, float] | None = None
    bias_init: float = 0.1


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int) -> nn.Sequential:
    """ReLU MLP ``in → hidden... → out`` with a linear output layer."""
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_dim, width), nn.ReLU()]
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class ActorCritic(nn.Module):
    """encoder(image) ⊕ vector → actor logits and critic value, sharing the encoder.

    For visnav: RGB-D (4, H, W) → 256-d feature, concatenated with the 8-d state → 264-d, actor
    264 → 256 → 128 → 6 logits, critic 264 → 256 → 128 → 1. Vector-only spaces go through an MLP
    encoder instead (no raw concatenation then).
    """

    def __init__(self, layout: ObservationLayout, n_outputs: int, config: PolicyConfig | None = None) -> None:
        """Args:
        layout: how observations split into image and vector parts.
        n_outputs: number of discrete actions (or continuous action dimensions).
        config: architecture options.
        """
        super().__init__()
        self.config = config = config or PolicyConfig()
        self.layout = layout
        self.n_outputs = n_outputs
        self.encoder = build_layout_encoder(layout, config.encoder, config.feature_dim, **dict(config.encoder_kwargs))
        if layout.image_shape is not None:
            self.fused_dim = config.feature_dim + layout.vector_dim
        else:
            self.fused_dim = config.feature_dim
        self.actor = mlp(self.fused_dim, config.actor_hidden, n_outputs)
        self.critic = mlp(self.fused_dim, config.critic_hidden, 1)
        he_normal_(self.actor, bias=config.bias_init)
        xavier_normal_(self.critic, bias=config.bias_init)

    def features(self, obs: Mapping[str, torch.Tensor] | torch.Tensor) -> torch.Tensor:
        """The fused (B, fused_dim) feature shared by actor and critic."""
        return encode_observation(self.layout, self.encoder, obs)

    def value_from_raw(self, raw: torch.Tensor) -> torch.Tensor:
        """Maps the critic's raw output (B, 1) to the value (B,), bounded if configured."""
        raw = raw.squeeze(-1)
        if self.config.value_bounds is None:
            return raw
        lo, hi = self.config.value_bounds
        return lo + (hi - lo) * torch.sigmoid(raw)

    def forward(self, obs: Mapping[str, torch.Tensor] | torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns ``(logits (B, n_outputs), value (B,))``."""
        fused = self.features(obs)
        return self.actor(fused), self.value_from_raw(self.critic(fused))

    def distribution(self, obs: Mapping[str, torch.Tensor] | torch.Tensor) -> torch.distributions.Categorical:
        """The softmax policy over the discrete actions."""
        logits, _ = self(obs)
        return torch.distributions.Categorical(logits=logits)

    @torch.no_grad()
    def act(self, obs: Mapping[str, torch.Tensor] | torch.Tensor, deterministic: bool = True) -> torch.Tensor:
        """Greedy (or sampled) actions (B,) for a batched observation."""
        return self.act_and_value(obs, deterministic)[0]

    @torch.no_grad()
    def act_and_value(self, obs: Mapping[str, torch.Tensor] | torch.Tensor,
                      deterministic: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """Greedy (or sampled) actions (B,) and the values V(s) (B,) of one forward pass."""
        logits, value = self(obs)
        if deterministic:
            return logits.argmax(dim=-1), value
        return torch.distributions.Categorical(logits=logits).sample(), value


class PositionalPolicy(nn.Module):
    """Calls an :class:`ActorCritic` with positional tensors in layout-key order (for ONNX export).

    Args:
        policy: the wrapped policy.
        value_scale: the value output is multiplied by this (e.g. ``1 / reward_scale`` of the run, so an
            exported value is in the env's reward units).
    """

    def __init__(self, policy: ActorCritic, value_scale: float = 1.0) -> None:
        super().__init__()
        self.policy = policy
        self.keys = policy.layout.keys
        self.value_scale = float(value_scale)

    def forward(self, *tensors: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits, value = self.policy(dict(zip(self.keys, tensors, strict=True)))
        return logits, value * self.value_scale if self.value_scale != 1.0 else value


def n_outputs_of(action_space: spaces.Space) -> int:
    """Actor output width: the number of actions (Discrete) or the action dimension (Box)."""
    if isinstance(action_space, spaces.Discrete):
        return int(action_space.n)
    if isinstance(action_space, spaces.Box):
        return math.prod(action_space.shape)
    raise TypeError(f"unsupported action space {type(action_space).__name__}")


def build_policy(
    observation_space: spaces.Space,
    action_space: spaces.Space,
    encoder: str = "res_attn_lite",
    scale_uint8: bool = True,
    image_keys: tuple[str, ...] | list[str] | None = None,
    **config_kwargs: Any,
) -> ActorCritic:
    """Builds an actor-critic for any Box / Dict-of-Box observation space.

    Args:
        observation_space: e.g. the preprocessed visnav Dict (float rgb, depth, state), the raw
            visnav Dict (uint8 images are then scaled by 1/255 inside), an image Box or a vector Box
            (which Boxes are images: :func:`visnav.models.obs_layout.is_image_box`).
        action_space: ``Discrete`` (logits) or ``Box`` (actor outputs one value per dimension).
        encoder: image encoder name: ``paper_cnn``, ``res_attn``, ``res_attn_lite``, ``transformer``.
        scale_uint8: scale uint8 images by 1/255 inside the policy.
        image_keys: the observation keys fed to the image encoder (``"obs"`` for a bare Box), the others
            being flattened into the vector; ``None`` = by :func:`~visnav.models.obs_layout.is_image_box`.
        **config_kwargs: further :class:`PolicyConfig` fields (``value_bounds=(0, 100)``, ...).

    Returns:
        The policy module.

    Raises:
        visnav.config.ConfigError: bad ``image_keys``, or an image too small for ``encoder``.
    """
    layout = ObservationLayout.from_space(observation_space, scale_uint8=scale_uint8, image_keys=image_keys)
    return ActorCritic(layout, n_outputs_of(action_space), PolicyConfig(encoder=encoder, **config_kwargs))


def visnav_observation_space(
    height: int = 64, width: int = 64, state_dim: int = 8, preprocessed: bool = True
) -> spaces.Dict:
    """The visnav observation space, raw (uint8) or after preprocessing (float [0, 1])."""
    import numpy as np

    if preprocessed:
        image = dict(low=0.0, high=1.0, dtype=np.float32)
    else:
        image = dict(low=0, high=255, dtype=np.uint8)
    return spaces.Dict(
        {
            "rgb": spaces.Box(shape=(3, height, width), **image),
            "depth": spaces.Box(shape=(1, height, width), **image),
            "state": spaces.Box(-np.inf, np.inf, shape=(state_dim,), dtype=np.float32),
        }
    )
