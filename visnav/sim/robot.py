"""The differential-drive robot: physical parameters and the 6 discrete commands."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visnav.config import ConfigError
from visnav.sim import kernels as K


@dataclass(frozen=True)
class RobotConfig:
    """Differential-drive robot.

    Attributes:
        radius: footprint radius in metres (collision when centre-to-surface clearance ≤ it).
        track_width: distance between the wheels in metres.
        v_ref: nominal speed in m/s (the discrete actions drive the outer wheel at it).
        v_max: wheel speed limit in m/s.
        wheel_tau: first-order lag time constant of each wheel in seconds.
        max_accel: wheel acceleration limit in m/s².
        physics_hz: kinematics integration rate.
        decision_hz: rate of decisions and camera frames.
        battery_initial: state of charge at reset, 0–1.
        battery_drain_idle: charge used per second standing still.
        battery_drain_per_mps: extra charge used per second per m/s of speed.
        battery_min: the episode ends below this charge.
        goal_radius: goal reached within this distance of the goal point, metres.
        proximity_distance: clearance below which the sustained-proximity rule counts, metres.
        proximity_time: seconds of sustained proximity that count as a collision.
        vehicle_yield_gap: a vehicle waits while the robot is this close ahead of its front.
        pedestrian_yield_gap: a pedestrian waits while the robot is this close ahead.
    """

    radius: float = 0.25
    track_width: float = 0.4
    v_ref: float = 2.0
    v_max: float = 4.0
    wheel_tau: float = 0.1
    max_accel: float = 2.0
    physics_hz: float = 50.0
    decision_hz: float = 15.0
    battery_initial: float = 1.0
    battery_drain_idle: float = 0.0005
    battery_drain_per_mps: float = 0.0006
    battery_min: float = 0.05
    goal_radius: float = 0.3
    proximity_distance: float = 0.5
    proximity_time: float = 0.5
    vehicle_yield_gap: float = 1.5
    pedestrian_yield_gap: float = 0.8

    def __post_init__(self) -> None:
        # every field has a closed range; NaN fails each comparison, so it is refused too
        for name, (low, high) in _RANGES.items():
            value = getattr(self, name)
            if not low <= value <= high:
                raise ConfigError(f"robot.{name}={value!r} outside [{low:g}, {high:g}]")
        if self.physics_hz < self.decision_hz:
            raise ConfigError("robot.physics_hz must be at least robot.decision_hz")
        if self.battery_initial == 0.0 or self.battery_min == 1.0:
            raise ConfigError("robot.battery_initial must be positive and robot.battery_min below 1")

    def physics_vector(self) -> np.ndarray:
        """Parameter vector read by the compiled step kernel."""
        return K.pack_vector(self, _PHYSICS_COLUMNS, K.PHYS_COLS)


#: the range of every field, wide enough for any real robot. The bounds keep the step finite and
#: bounded: a track width near 0 would give an infinite yaw rate, a physics rate of 1e9 a step that
#: never ends (physics ticks per decision = physics_hz / decision_hz).
_RANGES = {
    "radius": (0.01, 5.0), "track_width": (0.05, 5.0), "v_ref": (0.01, 20.0), "v_max": (0.01, 50.0),
    "wheel_tau": (1e-3, 10.0), "max_accel": (1e-3, 100.0), "physics_hz": (1.0, 1000.0),
    "decision_hz": (1.0, 1000.0), "battery_initial": (0.0, 1.0), "battery_drain_idle": (0.0, 1.0),
    "battery_drain_per_mps": (0.0, 1.0), "battery_min": (0.0, 1.0), "goal_radius": (0.01, 10.0),
    "proximity_distance": (0.0, 10.0), "proximity_time": (0.0, 60.0), "vehicle_yield_gap": (0.0, 50.0),
    "pedestrian_yield_gap": (0.0, 50.0),
}

_PHYSICS_COLUMNS = {
    "radius": K.P_RADIUS, "track_width": K.P_TRACK, "v_ref": K.P_VREF, "v_max": K.P_VMAX, "wheel_tau": K.P_TAU,
    "max_accel": K.P_ACC, "physics_hz": K.P_PHYS_HZ, "decision_hz": K.P_DEC_HZ,
    "battery_drain_idle": K.P_BATT_IDLE, "battery_drain_per_mps": K.P_BATT_SPEED, "battery_min": K.P_BATT_MIN,
    "goal_radius": K.P_GOAL_R, "proximity_distance": K.P_PROX_DIST, "proximity_time": K.P_PROX_TIME,
    "vehicle_yield_gap": K.P_YIELD_GAP, "pedestrian_yield_gap": K.P_PED_YIELD_GAP,
}


# The 6 discrete actions: steering angle δ in degrees (positive = left) or brake.
ACTION_NAMES = ("straight", "left_15", "right_15", "left_30", "right_30", "brake")
ACTION_STEER_DEG = np.array([0.0, 15.0, -15.0, 30.0, -30.0, 0.0])
BRAKE_ACTION = 5


def wheel_speeds(steer_deg: np.ndarray | float, speed: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Wheel commands for a steering angle δ: the outer wheel at ``speed``, the inner one slowed
    linearly, ``v_in = speed·(1 − |δ|/60°)``.

    Returns:
        ``(left, right)`` wheel speeds in m/s.
    """
    steer = np.asarray(steer_deg, dtype=np.float64)
    speed = np.asarray(speed, dtype=np.float64)
    inner = speed * (1.0 - np.abs(steer) / 60.0)
    left = np.where(steer > 0, inner, speed)
    right = np.where(steer < 0, inner, speed)
    return left, right


def discrete_wheel_table(v_ref: float) -> np.ndarray:
    """(6, 2) left/right wheel commands of the discrete actions."""
    left, right = wheel_speeds(ACTION_STEER_DEG, np.full(6, v_ref))
    table = np.stack([left, right], axis=1)
    table[BRAKE_ACTION] = 0.0
    return table
