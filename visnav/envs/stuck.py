"""Ending an episode early when the robot has stood still for too long (``stuck_timeout_s``).

The robot has no reverse gear and a minimum turn radius of about 0.6 m: stopped close in front
of an obstacle it is trapped for good, and the episode runs on, braking, until its time limit —
hundreds of identical decisions that teach a learner nothing but fill its batches (and its
imitation replay) with "brake". Driving benchmarks end such routes: the CARLA Leaderboard's
*agent blocked* test stops a route after the agent has not moved for a while. With
``stuck_timeout_s`` set, an episode whose robot has been slower than ``STOPPED_SPEED`` for that
many simulated seconds is truncated and reported as a time-out (``info["stuck"]`` tells the two
apart). Off by default, so evaluations keep the paper's time limit; a training run can turn it on
for its own envs only.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from visnav.envs.config import EnvConfig

#: m/s: a robot slower than this counts as standing still
STOPPED_SPEED = 0.05


class StuckMonitor:
    """Counts, per instance, the consecutive decisions the robot has been standing still.

    Args:
        n: number of instances.
        timeout_s: seconds of standing still that end an episode.
        decision_hz: decisions per simulated second.
    """

    def __init__(self, n: int, timeout_s: float, decision_hz: float) -> None:
        if timeout_s <= 0:
            raise ValueError(f"stuck_timeout_s={timeout_s} must be positive")
        self.limit = max(1, math.ceil(timeout_s * decision_hz))
        self._still = np.zeros(n, dtype=np.int64)

    @classmethod
    def for_config(cls, cfg: EnvConfig, n: int) -> StuckMonitor | None:
        """The monitor an env with :class:`~visnav.envs.config.EnvConfig` ``cfg`` and ``n`` instances needs
        (``None`` while ``stuck_timeout_s`` is off)."""
        if cfg.stuck_timeout_s is None:
            return None
        return cls(n, cfg.stuck_timeout_s, cfg.robot.decision_hz)

    def start(self, indices: np.ndarray) -> None:
        """Episodes of ``indices`` begin: their counters restart."""
        self._still[indices] = 0

    def update(self, speeds: np.ndarray) -> np.ndarray:
        """Every instance took a decision step and now drives at ``speeds`` (m/s); returns the
        (n,) mask of instances that have stood still for ``timeout_s``."""
        still = np.abs(speeds) < STOPPED_SPEED
        self._still = np.where(still, self._still + 1, 0)
        return self._still >= self.limit
