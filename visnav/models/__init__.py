"""Policy networks: the paper's encoders, the shared-encoder actor-critic, SB3 adapter, pruning."""

from visnav.models.obs_layout import ObservationLayout
from visnav.models.policy import (
    ActorCritic,
    PolicyConfig,
    PositionalPolicy,
    build_policy,
    visnav_observation_space,
)
from visnav.models.registration import FEATURE_DIM, register_encoder
from visnav.models.registry import available_encoders, build_encoder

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
