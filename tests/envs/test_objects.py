"""The optional, privileged ``objects`` observation: nearest obstacles and agents in the robot frame."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import visnav  # noqa: F401
from visnav.algos.envs import make_vector_env
from visnav.envs.objects import (
    OBJECT_FEATURES,
    OBJECT_RANGE_M,
    OBJECT_SCALE_M,
    OBJECT_SLOTS,
    OBJECT_SPEED_SCALE,
    OBJECTS_DIM,
    nearest_objects,
)
from visnav.sim import kernels as K
from visnav.sim import world as W

KEYS = ("rgb", "depth", "state", "objects")


def _sim(robot_pose, boxes, moving=None):
    """A stand-in simulator: one instance; ``boxes`` rows are (x, y, yaw, hl, hw); ``moving`` maps a
    row to (mode, speed, waiting)."""
    n = len(boxes)
    obstacles = np.zeros((1, max(n, 1), W.OBS_COLS))
    dynamics = np.zeros((1, max(n, 1), W.DYN_COLS))
    for j, (x, y, yaw, hl, hw) in enumerate(boxes):
        obstacles[0, j, [W.OBS_X, W.OBS_Y, W.OBS_YAW, W.OBS_HL, W.OBS_HW]] = x, y, yaw, hl, hw
        obstacles[0, j, W.OBS_ACTIVE] = obstacles[0, j, W.OBS_COLLIDES] = 1.0
    for j, (mode, speed, waiting) in (moving or {}).items():
        dynamics[0, j, W.DYN_MODE], dynamics[0, j, W.DYN_SPEED], dynamics[0, j, W.DYN_WAIT] = mode, speed, waiting
    robot = np.zeros((1, K.ROBOT_COLS))
    robot[0, K.R_X], robot[0, K.R_Y], robot[0, K.R_YAW] = robot_pose
    robot[0, K.R_T] = 1.0
    worlds = SimpleNamespace(obs_n=np.array([n]), obstacles=obstacles, dynamics=dynamics)
    return SimpleNamespace(worlds=worlds, robot=robot)


def _slots(sim) -> np.ndarray:
    return nearest_objects(sim, np.array([0]))[0].reshape(OBJECT_SLOTS, OBJECT_FEATURES)


def test_a_box_ahead_gives_its_nearest_face_centre_and_size():
    slot = _slots(_sim((0.0, 0.0, 0.0), [(5.0, 0.0, 0.0, 1.0, 0.5)]))
    np.testing.assert_allclose(slot[0], [4 / OBJECT_SCALE_M, 0, 5 / OBJECT_SCALE_M, 0, 1, 0,
                                         1 / OBJECT_SCALE_M, 0.5 / OBJECT_SCALE_M, 0, 0, 0, 1], atol=1e-6)
    assert not slot[1:].any()  # empty slots are zero


@settings(max_examples=60, deadline=None)
@given(tx=st.floats(-30, 30), ty=st.floats(-30, 30), turn=st.floats(-np.pi, np.pi), robot_yaw=st.floats(-np.pi, np.pi))
def test_features_do_not_change_when_the_whole_scene_moves_rigidly(tx, ty, turn, robot_yaw):
    boxes = [(3.0, 1.0, 0.3, 0.8, 0.2), (-2.0, 4.0, 1.2, 0.3, 0.3), (6.0, -2.5, -0.7, 2.0, 0.1)]
    moving = {1: (W.MODE_PEDESTRIAN, 1.2, 0.0)}
    reference = _slots(_sim((0.0, 0.0, robot_yaw), boxes, moving))
    c, s = np.cos(turn), np.sin(turn)

    def move(x, y):
        return c * x - s * y + tx, s * x + c * y + ty

    moved = [(*move(x, y), yaw + turn, hl, hw) for x, y, yaw, hl, hw in boxes]
    out = _slots(_sim((tx, ty, robot_yaw + turn), moved, moving))
    np.testing.assert_allclose(out, reference, atol=1e-4)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(-np.pi, np.pi),
                          st.floats(0.05, 2.0), st.floats(0.05, 2.0)), min_size=1, max_size=20))
def test_slots_hold_the_nearest_footprints_in_range_nearest_first(boxes):
    slot = _slots(_sim((0.0, 0.0, 0.0), boxes))
    present = slot[:, 11] > 0
    dist = np.hypot(slot[present, 0], slot[present, 1]) * OBJECT_SCALE_M
    assert np.all(np.diff(dist) >= -1e-4) and np.all(dist <= OBJECT_RANGE_M + 1e-4)

    def footprint_distance(x, y, yaw, hl, hw):  # robot at the origin, in the box's own frame
        lx, ly = -np.cos(yaw) * x - np.sin(yaw) * y, np.sin(yaw) * x - np.cos(yaw) * y
        return np.hypot(max(abs(lx) - hl, 0.0), max(abs(ly) - hw, 0.0))

    expected = sorted(d for d in (footprint_distance(*b) for b in boxes) if d <= OBJECT_RANGE_M)[:OBJECT_SLOTS]
    np.testing.assert_allclose(dist, expected, atol=1e-3)


def test_moving_agents_carry_their_velocity_and_waiting_ones_do_not():
    boxes = [(4.0, 0.0, np.pi / 2, 0.25, 0.25), (8.0, 0.0, np.pi / 2, 0.25, 0.25)]
    slot = _slots(_sim((0.0, 0.0, 0.0), boxes, {0: (W.MODE_PEDESTRIAN, 1.0, 0.0), 1: (W.MODE_PEDESTRIAN, 1.0, 0.5)}))
    np.testing.assert_allclose(slot[0, 8:11], [0.0, 1.0 / OBJECT_SPEED_SCALE, 1.0], atol=1e-6)  # crossing leftwards
    np.testing.assert_allclose(slot[1, 8:11], [0.0, 0.0, 1.0], atol=1e-6)  # waiting: no velocity, still an agent


def test_inactive_and_non_colliding_obstacles_are_left_out():
    sim = _sim((0.0, 0.0, 0.0), [(2.0, 0.0, 0.0, 0.2, 0.2), (3.0, 0.0, 0.0, 0.2, 0.2), (4.0, 0.0, 0.0, 0.2, 0.2)])
    sim.worlds.obstacles[0, 0, W.OBS_ACTIVE] = 0.0
    sim.worlds.obstacles[0, 1, W.OBS_COLLIDES] = 0.0
    slot = _slots(sim)
    assert slot[:, 11].sum() == 1 and np.isclose(slot[0, 2], 4.0 / OBJECT_SCALE_M)


def test_objects_key_in_single_and_vector_env_agree():
    env = gym.make("VisNav-Dense-v0", observation_keys=KEYS, width=32, height=32)
    obs, _ = env.reset(seed=2)
    assert obs["objects"].shape == (OBJECTS_DIM,) and env.observation_space["objects"].contains(obs["objects"])
    assert obs["objects"][11] == 1.0  # a dense scene has an obstacle in range
    vec = make_vector_env("VisNav-Dense-v0", 1, {"observation_keys": KEYS, "width": 32, "height": 32})
    vobs, _ = vec.reset(seed=2)
    np.testing.assert_array_equal(obs["objects"], vobs["objects"][0])
    for _ in range(20):
        obs, *_ = env.step(0)
        vobs, *_ = vec.step(np.array([0]))
    np.testing.assert_array_equal(obs["objects"], vobs["objects"][0])
