"""``ddpg``: Stable-Baselines3 DDPG in visnav's continuous action mode.

Paper settings: replay buffer 10⁶, target update rate τ 0.001, batch 64. A 10⁶-transition buffer of
64×64 RGB-D observations needs 33 GB (obs and next obs, uint8), more than the reference machine's
24 GB, so the default is 100,000 (3.3 GB); ``buffer_size: 1000000`` works at 32×32 (8.2 GB) or on a
bigger machine. The run refuses a buffer that would not fit in memory.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from stable_baselines3 import DDPG
from stable_baselines3.common.noise import NormalActionNoise

from visnav.algos.envs import make_vector_env
from visnav.algos.run import Run
from visnav.algos.sb3_base import ContinuousOffPolicyConfig, train_sb3


@dataclass
class Config(ContinuousOffPolicyConfig):
    """``ddpg`` options."""

    learning_rate: float = 1e-4
    """Adam learning rate (actor and critic)."""
    buffer_size: int = 100_000
    """Replay transitions (paper: 10⁶; see the module docstring for the memory)."""
    tau: float = 0.001
    """Target-network Polyak coefficient (paper: 0.001)."""
    action_noise: float = 0.1
    """σ of the Gaussian exploration noise on the normalised actions."""


def train(cfg: Config, run: Run) -> dict[str, Any]:
    """Trains SB3 DDPG with ``cfg``."""
    probe = make_vector_env(cfg.env_id, 1, cfg.env_kwargs, cfg.vectorization)
    dim = int(np.prod(probe.single_action_space.shape or (1,)))
    probe.close()
    noise = NormalActionNoise(mean=np.zeros(dim), sigma=np.full(dim, cfg.action_noise))
    return train_sb3(cfg, run, DDPG, {"action_noise": noise, **cfg.off_policy_kwargs()},
                     replay_buffer_size=cfg.buffer_size)
