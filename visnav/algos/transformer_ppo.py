"""``transformer-ppo``: the paper's Transformer-DRL baseline, PPO with the ``transformer`` encoder.

Patch embedding + multi-head self-attention (8 heads, 256-d, the paper's settings) as the features
extractor; everything else is :mod:`visnav.algos.ppo`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from stable_baselines3 import PPO

from visnav.algos import ppo
from visnav.algos.run import Run
from visnav.algos.sb3_base import train_sb3


@dataclass
class Config(ppo.Config):
    """``transformer-ppo`` options (PPO's, with the transformer encoder)."""

    encoder: str = "transformer"
    """Image encoder: the self-attention ``transformer`` (8 heads, 256-d)."""


def train(cfg: Config, run: Run) -> dict[str, Any]:
    """Trains SB3 PPO with the transformer encoder."""
    return train_sb3(cfg, run, PPO, cfg.sb3_kwargs())
