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
from visnav.algos.sb3_base import SB3Config, train_sb3


def continuous_env_kwargs(env_id: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """visnav envs default to the continuous action mode for the continuous-control baselines."""
    if env_id.split(":")[-1].startswith("VisNav-") and "action_mode" not in env_kwargs:
        return {**env_kwargs, "action_mode": "continuous"}
    return env_kwargs


@dataclass
class Config(SB3Config):
    """``sac`` options."""

    num_envs: int = 4
    """Parallel envs (each SB3 step collects one transition per env)."""
    ent_coef: float = 0.15
    """Fixed entropy temperature α (paper: 0.15); ``auto`` is SB3's learned temperature."""
    buffer_size: int = 100_000
    """Replay transitions (3.3 GB at 64×64; the paper's 10⁶ would take 33 GB)."""
    learning_starts: int = 1_000
    """Env steps of random actions before learning."""
    tau: float = 0.005
    """Target-network Polyak coefficient."""
    train_freq: int = 4
    """Env steps (per env) between updates."""
    gradient_steps: int = 1
    """Gradient steps per update."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.env_kwargs = continuous_env_kwargs(self.env_id, self.env_kwargs)


def train(cfg: Config, run: Run) -> dict[str, Any]:
    """Trains SB3 SAC with ``cfg``."""
    kwargs = {"ent_coef": cfg.ent_coef, "buffer_size": cfg.buffer_size, "learning_starts": cfg.learning_starts,
              "batch_size": cfg.batch_size, "tau": cfg.tau, "train_freq": cfg.train_freq,
              "gradient_steps": cfg.gradient_steps}
    return train_sb3(cfg, run, SAC, kwargs, replay_buffer_size=cfg.buffer_size)
