"""The optional ``route`` observation: look-ahead points of the reference path in the robot frame.

The 8-d ``state`` already holds the robot's cross-track error and heading error to the reference
path; ``route`` adds where that path goes next: the points ``ROUTE_LOOKAHEAD_M`` metres further
along it from the robot's projection, as ``(forward, left)`` offsets in the robot frame divided by
``ROUTE_SCALE_M`` (clipped to ±``STATE_CLIP``, like ``state``). It is the "target waypoints" input
of route-following driving agents (the CARLA Leaderboard, for one, gives agents their route): a
memoryless policy cannot otherwise tell a curve that starts in two metres from a straight road
before it drifts. Off by default (not in the paper's observation); ask for it with
``observation_keys=("rgb", "depth", "state", "route")``.
"""

from __future__ import annotations

import numpy as np

from visnav.sim import kernels as K
from visnav.sim.geometry import to_frame

#: arc-length distances ahead of the robot's projection on the path, metres
ROUTE_LOOKAHEAD_M = (1.0, 2.0, 3.0, 4.5)
#: offsets are divided by this (so they are O(1), like the standardised ``state``)
ROUTE_SCALE_M = 4.0
ROUTE_DIM = 2 * len(ROUTE_LOOKAHEAD_M)


def route_points(sim, indices: np.ndarray) -> np.ndarray:
    """(len(indices), ROUTE_DIM) float32 look-ahead offsets for the simulator instances ``indices``."""
    out = np.zeros((len(indices), ROUTE_DIM), dtype=np.float32)
    for row, i in enumerate(indices):
        n = int(sim.worlds.path_n[i])
        if n:
            robot = sim.robot[i]
            out[row] = route_offsets(sim.worlds.path[i, :n], robot[K.R_S], robot[K.R_X], robot[K.R_Y], robot[K.R_YAW])
    return out


def route_offsets(path: np.ndarray, s: float, x: float, y: float, yaw: float) -> np.ndarray:
    """The ``route`` observation (ROUTE_DIM,) float32 of a robot at ``(x, y, yaw)`` whose projection on
    ``path`` (rows ``x, y, heading, s``) is at arc length ``s``."""
    ahead = s + np.asarray(ROUTE_LOOKAHEAD_M)
    px = np.interp(ahead, path[:, 3], path[:, 0])
    py = np.interp(ahead, path[:, 3], path[:, 1])
    forward, left = to_frame(px, py, x, y, yaw)
    out = np.empty(ROUTE_DIM, dtype=np.float32)
    out[0::2] = forward / ROUTE_SCALE_M
    out[1::2] = left / ROUTE_SCALE_M
    return np.clip(out, -K.STATE_CLIP, K.STATE_CLIP, out=out)
