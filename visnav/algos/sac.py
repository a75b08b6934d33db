"""``sac``: Stable-Baselines3 SAC in visnav's continuous action mode (steering, speed in [−1, 1]).

Paper settings: fixed temperature 0.15 ("0.2 default, 0.15 after tuning"), γ 0.99, batch 64.
The replay buffer stores uint8 observations twice (obs and next obs: SB3's Dict buffer has no
memory optimisation): 32.8 kB per transition at 64×64, so the default 100,000 transitions take
3.3 GB; the run refuses a buffer that would not fit in memory.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from stable_baselines3 import SAC

from visnav.algos.run import Run
from visnav.algos.sb3_base import ContinuousOffPolicyConfig, train_sb3


@dataclass
class Config(ContinuousOffPolicyConfig):
    """``sac`` options."""

    ent_coef: float = 0.15
    """Fixed entropy temperature α (paper: 0.15); ``auto`` is SB3's learned temperature."""
    buffer_size: int = 100_000
    """Replay transitions (3.3 GB at 64×64; the paper's 10⁶ would take 33 GB)."""


def train(cfg: Config, run: Run) -> dict[str, Any]:
    """Trains SB3 SAC with ``cfg``."""
    return train_sb3(cfg, run, SAC, {"ent_coef": cfg.ent_coef, **cfg.off_policy_kwargs()},
                     replay_buffer_size=cfg.buffer_size)
