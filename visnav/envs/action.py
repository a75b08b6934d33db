"""Action parts: how an agent's action becomes left/right wheel commands.

Registered by name (``discrete``, ``continuous``, ``interpolation``); the environment takes
the name from its config. Each part maps a *batch* of actions to a (N, 2) wheel array.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from visnav.config import ConfigError
from visnav.sim.robot import ACTION_STEER_DEG, RobotConfig, discrete_wheel_table, wheel_speeds

MAX_STEER_DEG = 30.0


@dataclass(frozen=True)
class ActionConfig:
    """Attributes:
        mode: ``discrete`` (6 actions), ``continuous`` (steering, speed) or ``interpolation``
            (the paper's action interpolation: softmax-weighted mean of the discrete actions).
        max_speed: continuous mode: speed at action +1, m/s.
        interpolation_temperature: interpolation mode: the action vector in [−1, 1]^6 is
            multiplied by this before the softmax.
        interpolation_smoothing: interpolation mode: exponential smoothing of successive
            wheel commands (0 = none, 0.9 = heavy).
    """

    mode: str = "discrete"
    max_speed: float = 4.0
    interpolation_temperature: float = 5.0
    interpolation_smoothing: float = 0.5

    def __post_init__(self) -> None:
        if self.mode not in ACTION_PARTS:
            raise ConfigError(f"action mode {self.mode!r} is not one of {sorted(ACTION_PARTS)}")
        if not 0.0 <= self.interpolation_smoothing < 1.0:
            raise ConfigError("interpolation_smoothing must be in [0, 1)")


class DiscreteActions:
    """``Discrete(6)``: straight, left 15°, right 15°, left 30°, right 30°, brake."""

    def __init__(self, cfg: ActionConfig, robot: RobotConfig, n: int) -> None:
        self.space = spaces.Discrete(6)
        self.table = discrete_wheel_table(robot.v_ref)

    def reset(self, i: int) -> None:
        """Discrete commands carry no memory between steps."""

    def wheels(self, actions: np.ndarray) -> np.ndarray:
        a = np.asarray(actions, dtype=np.int64).reshape(-1)
        listed = a.tolist()  # batches are small: Python's min/max beat two NumPy reductions
        if min(listed) < 0 or max(listed) > 5:
            raise ValueError(f"discrete actions must be in 0..5, got {a}")
        return self.table.take(a, axis=0)


class ContinuousActions:
    """``Box([-1, 1]^2)``: steering angle (±30°) and speed ([0, max_speed]) normalised."""

    def __init__(self, cfg: ActionConfig, robot: RobotConfig, n: int) -> None:
        self.space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.max_speed = min(cfg.max_speed, robot.v_max)

    def reset(self, i: int) -> None:
        """Continuous commands carry no memory between steps."""

    def wheels(self, actions: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(-1, 2), -1.0, 1.0)
        steer = a[:, 0] * MAX_STEER_DEG
        speed = (a[:, 1] + 1.0) * 0.5 * self.max_speed
        left, right = wheel_speeds(steer, speed)
        return np.stack([left, right], axis=1)


class InterpolatedActions:
    """``Box([-1, 1]^6)``: scores of the 6 discrete actions; the command is their
    softmax-weighted mean, exponentially smoothed over time (smooth driving)."""

    def __init__(self, cfg: ActionConfig, robot: RobotConfig, n: int) -> None:
        self.space = spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)
        self.table = discrete_wheel_table(robot.v_ref)
        self.temperature = cfg.interpolation_temperature
        self.alpha = cfg.interpolation_smoothing
        self.previous = np.full((n, 2), np.nan)

    def reset(self, i: int) -> None:
        self.previous[i] = np.nan

    def wheels(self, actions: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(-1, 6), -1.0, 1.0) * self.temperature
        w = np.exp(a - a.max(axis=1, keepdims=True))
        w /= w.sum(axis=1, keepdims=True)
        cmd = w @ self.table
        prev = self.previous[: len(cmd)]
        smoothed = np.where(np.isnan(prev), cmd, self.alpha * prev + (1.0 - self.alpha) * cmd)
        self.previous[: len(cmd)] = smoothed
        return smoothed


ACTION_PARTS: dict[str, Callable] = {
    "discrete": DiscreteActions,
    "continuous": ContinuousActions,
    "interpolation": InterpolatedActions,
}

__all__ = ["ACTION_PARTS", "ACTION_STEER_DEG", "ActionConfig"]
