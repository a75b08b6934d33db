"""Reward: the paper's terms in one typed config, with the progress-proportional rule.

Positive per-step terms are paid in proportion to *new* forward progress along the route in
that step (relative to the distance covered at ``v_ref``), so standing still or driving back
and forth short of the goal earns nothing, while negative terms apply in full. Without this,
the paper's +2/+1 per-step bonuses make loitering worth more than the +100 goal reward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visnav.config import ConfigError
from visnav.sim import kernels as K


@dataclass(frozen=True)
class RewardConfig:
    """Reward terms (paper values as defaults).

    Attributes:
        goal: terminal reward for reaching the goal.
        collision: terminal penalty (given as a positive number) for a collision.
        path_bonus: per-step bonus when |CTE| ≤ ``path_tight``.
        path_penalty: per-step penalty when |CTE| > ``path_loose``.
        path_tight: CTE bound of the bonus, metres.
        path_loose: CTE bound of the penalty, metres.
        speed_bonus: per-step bonus for ``speed_low`` ≤ v ≤ ``speed_high``.
        speed_low_penalty: per-step penalty below ``speed_low``.
        speed_high_penalty: per-step penalty above ``speed_high``.
        speed_low: m/s.
        speed_high: m/s.
        progress_scaled: pay positive per-step terms in proportion to new progress.
        gamma: discount factor used by learners and by the value metrics.
    """

    goal: float = 100.0
    collision: float = 50.0
    path_bonus: float = 2.0
    path_penalty: float = 1.0
    path_tight: float = 0.2
    path_loose: float = 0.5
    speed_bonus: float = 1.0
    speed_low_penalty: float = 0.5
    speed_high_penalty: float = 1.0
    speed_low: float = 1.0
    speed_high: float = 3.0
    progress_scaled: bool = True
    gamma: float = 0.99

    def __post_init__(self) -> None:
        if self.path_tight > self.path_loose:
            raise ConfigError("path_tight must not exceed path_loose")
        if self.speed_low > self.speed_high:
            raise ConfigError("speed_low must not exceed speed_high")
        if not 0.0 < self.gamma <= 1.0:
            raise ConfigError(f"gamma={self.gamma} outside (0, 1]")

    def vector(self) -> np.ndarray:
        """Parameter vector read by the compiled step kernel."""
        return K.pack_vector(self, _REWARD_COLUMNS, K.REWARD_COLS)


_REWARD_COLUMNS = {
    "goal": K.RW_GOAL, "collision": K.RW_COLLISION, "path_bonus": K.RW_PATH_BONUS,
    "path_penalty": K.RW_PATH_PENALTY, "path_tight": K.RW_PATH_TIGHT, "path_loose": K.RW_PATH_LOOSE,
    "speed_bonus": K.RW_SPEED_BONUS, "speed_low_penalty": K.RW_SPEED_LOW_PEN,
    "speed_high_penalty": K.RW_SPEED_HIGH_PEN, "speed_low": K.RW_SPEED_LO, "speed_high": K.RW_SPEED_HI,
    "progress_scaled": K.RW_PROGRESS_SCALED,
}
