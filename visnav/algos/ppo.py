"""``ppo``: Stable-Baselines3 PPO with our encoder as features extractor (the paper's PPO baseline).

Paper settings: clip 0.2, learning rate 1.5e-4 ("3e-4 default, 1.5e-4 after tuning for navigation"),
batch size 64. ``n_steps`` × ``num_envs`` samples per rollout, ``n_epochs`` passes over them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from stable_baselines3 import PPO

from visnav.algos.run import Run
from visnav.algos.sb3_base import SB3Config, train_sb3


@dataclass
class Config(SB3Config):
    """``ppo`` options."""

    learning_rate: float = 1.5e-4
    """Adam learning rate (paper: 1.5e-4)."""
    clip_range: float = 0.2
    """PPO clipping coefficient (paper: 0.2)."""
    n_steps: int = 128
    """Rollout length per env (128 × 16 envs = 2,048 samples per update, SB3's default batch of data)."""
    n_epochs: int = 10
    """Optimisation epochs per rollout."""
    gae_lambda: float = 0.95
    """GAE λ."""
    ent_coef: float = 0.01
    """Entropy bonus."""
    vf_coef: float = 0.5
    """Value-loss weight."""
    max_grad_norm: float = 10.0
    """Gradient clipping (10, as for every learner here)."""

    def sb3_kwargs(self) -> dict[str, Any]:
        """The PPO constructor arguments of this config."""
        return {"clip_range": self.clip_range, "n_steps": self.n_steps, "n_epochs": self.n_epochs,
                "batch_size": self.batch_size, "gae_lambda": self.gae_lambda, "ent_coef": self.ent_coef,
                "vf_coef": self.vf_coef, "max_grad_norm": self.max_grad_norm}


def train(cfg: Config, run: Run) -> dict[str, Any]:
    """Trains SB3 PPO with ``cfg``."""
    return train_sb3(cfg, run, PPO, cfg.sb3_kwargs())
