"""Action parts: how an agent's action becomes left/right wheel commands.

Registered by name (``discrete``, ``continuous``, ``interpolation``, ``twist``); the environment takes
the name from its config. Each part maps a *batch* of actions to a (N, 2) wheel array.

Every batch is checked first (:func:`check_actions`), at the env's boundary, before anything reaches
the simulator: a wrong shape, a dtype that is no number (``None``, a string), a fractional or
out-of-range discrete action, or a NaN/inf Box action raises ``TypeError``/``ValueError`` naming the
action and the action space, as Gymnasium's spaces define them. Finite Box actions outside
``[-1, 1]`` are clipped, as before.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from visnav.config import ConfigError
from visnav.sim.robot import ACTION_STEER_DEG, RobotConfig, discrete_wheel_table, wheel_speeds

MAX_STEER_DEG = 30.0

_INTEGER_KINDS = frozenset("iu")  # NumPy dtype kinds a Discrete action may have (bool is none of them)
_NUMBER_KINDS = frozenset("iuf")  # ... and a Box action
_PYTHON_CHECK_SIZE = 48  # up to this many values the finiteness check loops in Python (see _all_finite)


def check_actions(actions: object, space: spaces.Space, n: int, kinds: frozenset[str]) -> np.ndarray:
    """``actions`` as an array of ``n`` actions of ``space``, or a clear error naming both.

    The batch is the env's: the single env passes its one action as a batch of one, so the errors
    show that action and the shape of one action. Cheap on purpose (the step's hot path): one
    ``asarray``, a dtype and a shape comparison, and one ``isfinite`` for float batches.

    Args:
        actions: what the caller passed (array-like).
        space: the space of *one* action.
        n: the batch size the env steps.
        kinds: the dtype kinds accepted (integers for ``Discrete``, numbers for ``Box``).

    Raises:
        TypeError: the actions are not numbers of an accepted kind (``None``, strings, objects,
            bools, complex, floats for a ``Discrete`` space).
        ValueError: the shape is not ``(n, *space.shape)``, or a float action is NaN or infinite.
    """
    a = np.asarray(actions)
    if a.dtype.kind not in kinds:
        want = "integers" if kinds == _INTEGER_KINDS else "numbers"
        raise TypeError(f"invalid {_shown(a)} for {space}: its actions are {want}, got dtype {a.dtype}")
    if a.shape != (n, *space.shape):
        if a.ndim and len(a) == 1:  # the single env's action (or a batch of one)
            raise ValueError(f"invalid {_shown(a)} for {space}: an action has shape {space.shape}, "
                             f"got shape {a.shape[1:]}")
        raise ValueError(f"expected {n} actions of {space} (shape {(n, *space.shape)}), got shape {a.shape}")
    if a.dtype.kind == "f" and not _all_finite(a):
        bad = int(np.flatnonzero(~np.isfinite(a.reshape(n, -1)).all(axis=1))[0])
        raise ValueError(f"invalid {_shown(a, bad)} for {space}: NaN and infinite values are not actions")
    return a


def _all_finite(a: np.ndarray) -> bool:
    """Whether every value of float array ``a`` is finite; Python's loop beats two NumPy calls on
    the few values of a usual batch (0.2 against 1 µs for one env), NumPy wins on large ones."""
    if a.size <= _PYTHON_CHECK_SIZE:
        return all(map(math.isfinite, a.ravel().tolist()))
    return bool(np.isfinite(a).all())


def _shown(a: np.ndarray, i: int | None = None) -> str:
    """How an error names the action: the single env's action itself, instance ``i``'s of a batch, or
    the batch (``tolist`` of a slice works for every dtype, objects included)."""
    if a.ndim and len(a) == 1:
        return f"action {a[:1].tolist()[0]!r}"
    if i is not None:
        return f"action {a[i : i + 1].tolist()[0]!r} of instance {i}"
    return f"actions {a.tolist()!r}" if a.size <= 12 else f"actions of shape {a.shape}"


@dataclass(frozen=True)
class ActionConfig:
    """Attributes:
        mode: ``discrete`` (6 actions), ``continuous`` (steering, speed), ``interpolation``
            (the paper's action interpolation: softmax-weighted mean of the discrete actions) or
            ``twist`` (forward speed in m/s and yaw rate in rad/s, a ROS ``cmd_vel``).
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
            raise ConfigError(f"action.interpolation_smoothing={self.interpolation_smoothing!r} outside [0, 1)")
        if not 0.0 < self.max_speed <= 50.0:  # NaN fails the comparison too
            raise ConfigError(f"action.max_speed={self.max_speed!r} outside (0, 50]")
        if not 0.0 < self.interpolation_temperature <= 1000.0:  # softmax weights stay finite: exp(≤ 2·1000) fits
            raise ConfigError(f"action.interpolation_temperature={self.interpolation_temperature!r} outside (0, 1000]")


class DiscreteActions:
    """``Discrete(6)``: straight, left 15°, right 15°, left 30°, right 30°, brake."""

    def __init__(self, cfg: ActionConfig, robot: RobotConfig, n: int) -> None:
        self.space = spaces.Discrete(6)
        self.table = discrete_wheel_table(robot.v_ref)
        self.n = n

    def reset(self, i: int) -> None:
        """Discrete commands carry no memory between steps."""

    def wheels(self, actions: np.ndarray) -> np.ndarray:
        a = check_actions(actions, self.space, self.n, _INTEGER_KINDS)
        listed = a.tolist()  # batches are small: Python's min/max beat two NumPy reductions
        if min(listed) < 0 or max(listed) > 5:
            bad = next(i for i, x in enumerate(listed) if not 0 <= x <= 5)
            raise ValueError(f"invalid {_shown(a, bad)} for {self.space}: actions are 0..5")
        return self.table.take(a, axis=0)


class ContinuousActions:
    """``Box([-1, 1]^2)``: steering angle (±30°) and speed ([0, max_speed]) normalised."""

    def __init__(self, cfg: ActionConfig, robot: RobotConfig, n: int) -> None:
        self.space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.max_speed = min(cfg.max_speed, robot.v_max)
        self.n = n

    def reset(self, i: int) -> None:
        """Continuous commands carry no memory between steps."""

    def wheels(self, actions: np.ndarray) -> np.ndarray:
        a = np.clip(check_actions(actions, self.space, self.n, _NUMBER_KINDS).astype(np.float64), -1.0, 1.0)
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
        self.previous = np.full((n, 2), np.nan)  # NaN = no previous command (the first of an episode)
        self.n = n

    def reset(self, i: int) -> None:
        self.previous[i] = np.nan

    def wheels(self, actions: np.ndarray) -> np.ndarray:
        a = check_actions(actions, self.space, self.n, _NUMBER_KINDS).astype(np.float64)
        a = np.clip(a, -1.0, 1.0) * self.temperature
        w = np.exp(a - a.max(axis=1, keepdims=True))
        w /= w.sum(axis=1, keepdims=True)
        cmd = w @ self.table
        prev = self.previous[: len(cmd)]
        smoothed = np.where(np.isnan(prev), cmd, self.alpha * prev + (1.0 - self.alpha) * cmd)
        self.previous[: len(cmd)] = smoothed
        return smoothed


class TwistActions:
    """``Box``: forward speed ``v`` (m/s, ±``v_max``) and yaw rate ``ω`` (rad/s, ±``2·v_max/track``), the
    differential drive's ``left = v − ω·track/2``, ``right = v + ω·track/2`` (what a ROS ``Twist`` on
    ``cmd_vel`` asks of a robot base). Out-of-range commands are clipped to the space."""

    def __init__(self, cfg: ActionConfig, robot: RobotConfig, n: int) -> None:
        v, w = robot.v_max, 2.0 * robot.v_max / robot.track_width
        self.space = spaces.Box(np.array([-v, -w], dtype=np.float32), np.array([v, w], dtype=np.float32))
        self.low, self.high = np.array([-v, -w]), np.array([v, w])
        self.half_track = 0.5 * robot.track_width
        self.n = n

    def reset(self, i: int) -> None:
        """Twist commands carry no memory between steps."""

    def wheels(self, actions: np.ndarray) -> np.ndarray:
        a = np.clip(check_actions(actions, self.space, self.n, _NUMBER_KINDS).astype(np.float64), self.low, self.high)
        half = a[:, 1] * self.half_track
        return np.stack([a[:, 0] - half, a[:, 0] + half], axis=1)


ACTION_PARTS: dict[str, Callable] = {
    "discrete": DiscreteActions,
    "continuous": ContinuousActions,
    "interpolation": InterpolatedActions,
    "twist": TwistActions,
}

__all__ = ["ACTION_PARTS", "ACTION_STEER_DEG", "ActionConfig", "check_actions"]
