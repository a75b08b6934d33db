"""A scripted reference agent that reads only the observation (for tests and sanity checks).

It steers against the heading error and the cross-track error from the ``state`` vector and
brakes when the depth image shows something close ahead. It is a smoke test of the pipeline,
not a navigation method.
"""

from __future__ import annotations

import math

import numpy as np

from visnav.sim.robot import ACTION_STEER_DEG


def lane_keeper_action(obs: dict[str, np.ndarray], brake_distance: float = 1.2, depth_range: float = 20.0) -> int:
    """Scripted action: proportional steering on heading and cross-track error, brake if close."""
    state = obs["state"]
    heading_err = math.atan2(float(state[4]), float(state[5]))
    cte = float(state[6])
    steer = math.degrees(-1.6 * heading_err - 1.2 * cte)
    if "depth" in obs:
        d = obs["depth"][0]
        h, w = d.shape
        # rows at the horizon only see the floor far away, so anything near there is an obstacle
        centre = d[h // 2 - max(1, h // 8) : h // 2 + 1, w * 3 // 8 : w * 5 // 8]
        if centre.size and centre.min() * depth_range / 255.0 < brake_distance:
            return 5
    return int(np.argmin(np.abs(ACTION_STEER_DEG[:5] - steer)))


class LaneKeeper:
    """:func:`lane_keeper_action` behind the agent interface (``reset``, ``act``)."""

    def reset(self) -> None:
        """Stateless."""

    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> int:
        """The scripted action for ``obs``."""
        return lane_keeper_action(obs)
