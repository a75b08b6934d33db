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
        if self.physics_hz < self.decision_hz:
            raise ConfigError("physics_hz must be at least decision_hz")
        if not 0.0 < self.battery_initial <= 1.0:
            raise ConfigError(f"battery_initial={self.battery_initial} outside (0, 1]")
        for name in ("radius", "track_width", "v_ref", "v_max", "wheel_tau", "max_accel", "goal_radius"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be positive")

    def physics_vector(self) -> np.ndarray:
        """Parameter vector read by the compiled step kernel."""
        return K.pack_vector(self, _PHYSICS_COLUMNS, K.PHYS_COLS)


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
