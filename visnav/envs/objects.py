"""The optional, privileged ``objects`` observation: the nearest obstacles and agents as ground truth.

A diagnostic and teacher input, not a sensor: it reads the simulator's obstacle table, which no
robot has. It answers "is the gap between the learner and the planner one of perception?": a
policy that gets ``objects`` besides its camera sees, exactly, everything the planner plans with
near the robot (the planner also knows the map beyond; ``route`` gives the path ahead). Training a
privileged policy first and a camera policy from it is "learning by cheating" (Chen et al., CoRL
2019). Off unless asked for with ``observation_keys=(..., "objects")``.

Each of the ``OBJECT_SLOTS`` nearest active, collidable obstacles within ``OBJECT_RANGE_M`` (by
the distance from the robot to the obstacle's footprint) fills one slot of ``OBJECT_FEATURES``
values, nearest first, in the robot frame (x forward, y left), lengths divided by
``OBJECT_SCALE_M``: the nearest footprint point (x, y), the centre (x, y), the footprint's
heading (cos, sin) and half-length, half-width, the agent's velocity (x, y; 0 for static
obstacles and waiting agents, in m/s divided by ``OBJECT_SPEED_SCALE``), a moving-agent flag and a
presence flag (empty slots are all zero).
"""

from __future__ import annotations

import numpy as np

from visnav.sim import kernels as K
from visnav.sim import world as W
from visnav.sim.geometry import to_frame

OBJECT_SLOTS = 12
OBJECT_FEATURES = 12
OBJECTS_DIM = OBJECT_SLOTS * OBJECT_FEATURES
OBJECT_RANGE_M = 15.0
OBJECT_SCALE_M = 4.0
OBJECT_SPEED_SCALE = 2.0


def nearest_objects(sim, indices: np.ndarray) -> np.ndarray:
    """(len(indices), OBJECTS_DIM) float32 object slots for the simulator instances ``indices``."""
    out = np.zeros((len(indices), OBJECT_SLOTS, OBJECT_FEATURES), dtype=np.float32)
    for row, i in enumerate(indices):
        n = int(sim.worlds.obs_n[i])
        if n == 0:
            continue
        obs = sim.worlds.obstacles[i, :n]
        dyn = sim.worlds.dynamics[i, :n]
        live = (obs[:, W.OBS_ACTIVE] != 0) & (obs[:, W.OBS_COLLIDES] != 0)
        if not live.any():
            continue
        obs, dyn = obs[live], dyn[live]
        robot = sim.robot[i]
        rx, ry, ryaw = robot[K.R_X], robot[K.R_Y], robot[K.R_YAW]
        # the robot in each footprint's frame → the footprint's nearest point
        lx, ly = to_frame(rx, ry, obs[:, W.OBS_X], obs[:, W.OBS_Y], obs[:, W.OBS_YAW])
        lx = np.clip(lx, -obs[:, W.OBS_HL], obs[:, W.OBS_HL])
        ly = np.clip(ly, -obs[:, W.OBS_HW], obs[:, W.OBS_HW])
        c, s = np.cos(obs[:, W.OBS_YAW]), np.sin(obs[:, W.OBS_YAW])
        px, py = obs[:, W.OBS_X] + c * lx - s * ly, obs[:, W.OBS_Y] + s * lx + c * ly
        dist = np.hypot(px - rx, py - ry)
        near = np.flatnonzero(dist <= OBJECT_RANGE_M)
        near = near[np.argsort(dist[near], kind="stable")][:OBJECT_SLOTS]
        if near.size == 0:
            continue
        o, d = obs[near], dyn[near]
        slot = out[row, : near.size]
        slot[:, 0], slot[:, 1] = to_frame(px[near], py[near], rx, ry, ryaw)
        slot[:, 2], slot[:, 3] = to_frame(o[:, W.OBS_X], o[:, W.OBS_Y], rx, ry, ryaw)
        slot[:, :4] /= OBJECT_SCALE_M
        rel_yaw = o[:, W.OBS_YAW] - ryaw
        slot[:, 4], slot[:, 5] = np.cos(rel_yaw), np.sin(rel_yaw)
        slot[:, 6] = o[:, W.OBS_HL] / OBJECT_SCALE_M
        slot[:, 7] = o[:, W.OBS_HW] / OBJECT_SCALE_M
        agent = d[:, W.DYN_MODE] != W.MODE_STATIC
        moving = agent & (d[:, W.DYN_WAIT] <= 0.0) & (robot[K.R_T] >= d[:, W.DYN_START_T])
        speed = np.where(moving, d[:, W.DYN_SPEED], 0.0) / OBJECT_SPEED_SCALE
        slot[:, 8], slot[:, 9] = speed * np.cos(rel_yaw), speed * np.sin(rel_yaw)
        slot[:, 10] = agent
        slot[:, 11] = 1.0
    return np.clip(out.reshape(len(indices), OBJECTS_DIM), -K.STATE_CLIP, K.STATE_CLIP)

