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

from visnav.algos.run import Run
from visnav.algos.sac import continuous_env_kwargs
from visnav.algos.sb3_base import SB3Config, train_sb3


@dataclass
class Config(SB3Config):
    """``ddpg`` options."""

    num_envs: int = 4
    """Parallel envs."""
    learning_rate: float = 1e-4
    """Adam learning rate (actor and critic)."""
    buffer_size: int = 100_000
    """Replay transitions (paper: 10⁶; see the module docstring for the memory)."""
    tau: float = 0.001
    """Target-network Polyak coefficient (paper: 0.001)."""
    learning_starts: int = 1_000
    """Env steps of random actions before learning."""
    action_noise: float = 0.1
    """σ of the Gaussian exploration noise on the normalised actions."""
    train_freq: int = 4
    """Env steps (per env) between updates."""
    gradient_steps: int = 1
    """Gradient steps per update."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.env_kwargs = continuous_env_kwargs(self.env_id, self.env_kwargs)


def train(cfg: Config, run: Run) -> dict[str, Any]:
    """Trains SB3 DDPG with ``cfg``."""
    from visnav.algos.envs import make_vector_env

    probe = make_vector_env(cfg.env_id, 1, cfg.env_kwargs, cfg.vectorization)
    dim = int(np.prod(probe.single_action_space.shape or (1,)))
    probe.close()
    noise = NormalActionNoise(mean=np.zeros(dim), sigma=np.full(dim, cfg.action_noise))
    kwargs = {"buffer_size": cfg.buffer_size, "tau": cfg.tau, "learning_starts": cfg.learning_starts,
              "batch_size": cfg.batch_size, "action_noise": noise, "train_freq": cfg.train_freq,
              "gradient_steps": cfg.gradient_steps}
    return train_sb3(cfg, run, DDPG, kwargs, replay_buffer_size=cfg.buffer_size)
