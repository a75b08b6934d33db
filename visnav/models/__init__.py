"""Policy networks: the paper's encoders, the shared-encoder actor-critic, SB3 adapter, pruning."""

from visnav.models.obs_layout import ObservationLayout
from visnav.models.policy import (
    ActorCritic,
    PolicyConfig,
    PositionalPolicy,
    build_policy,
    visnav_observation_space,
)
from visnav.models.registry import FEATURE_DIM, available_encoders, build_encoder, register_encoder

__all__ = [
    "FEATURE_DIM",
    "ActorCritic",
    "ObservationLayout",
    "PolicyConfig",
    "PositionalPolicy",
    "available_encoders",
    "build_encoder",
    "build_policy",
    "register_encoder",
    "visnav_observation_space",
]
