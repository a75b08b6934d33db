"""The optional ``route`` observation: look-ahead points of the reference path in the robot frame."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import visnav  # noqa: F401
from visnav.algos.envs import make_vector_env
from visnav.config import ConfigError
from visnav.envs.route import ROUTE_DIM, ROUTE_LOOKAHEAD_M, ROUTE_SCALE_M, route_points
from visnav.sim import kernels as K

KEYS = ("rgb", "depth", "state", "route")


def _straight_sim(x0: float, y0: float, yaw: float):
    """A stand-in simulator: one instance, path along +x from 0 to 50 m, robot at (x0, y0, yaw)."""
    s = np.linspace(0.0, 50.0, 501)
    path = np.zeros((1, 600, 4))
    path[0, :501, 0], path[0, :501, 3] = s, s
    robot = np.zeros((1, 16))
    robot[0, K.R_X], robot[0, K.R_Y], robot[0, K.R_YAW], robot[0, K.R_S] = x0, y0, yaw, x0
    return SimpleNamespace(worlds=SimpleNamespace(path=path, path_n=np.array([501])), robot=robot)


@settings(max_examples=60, deadline=None)
@given(x0=st.floats(0.0, 40.0), y0=st.floats(-1.0, 1.0), yaw=st.floats(-np.pi, np.pi))
def test_route_points_are_the_path_ahead_in_the_robot_frame(x0, y0, yaw):
    out = route_points(_straight_sim(x0, y0, yaw), np.array([0]))[0]
    d = np.asarray(ROUTE_LOOKAHEAD_M)
    forward = np.cos(yaw) * d - np.sin(yaw) * y0
    left = -np.sin(yaw) * d - np.cos(yaw) * y0
    np.testing.assert_allclose(out[0::2], forward / ROUTE_SCALE_M, atol=1e-5)
    np.testing.assert_allclose(out[1::2], left / ROUTE_SCALE_M, atol=1e-5)


def test_route_key_in_single_and_vector_env_agree():
    env = gym.make("VisNav-Curve-v0", observation_keys=KEYS, width=32, height=32)
    obs, _ = env.reset(seed=3)
    assert obs["route"].shape == (ROUTE_DIM,) and env.observation_space["route"].contains(obs["route"])
    # at the start the robot stands on the path facing along it: points straight ahead
    np.testing.assert_allclose(obs["route"][0], ROUTE_LOOKAHEAD_M[0] / ROUTE_SCALE_M, atol=0.02)
    vec = make_vector_env("VisNav-Curve-v0", 1, {"observation_keys": KEYS, "width": 32, "height": 32})
    vobs, _ = vec.reset(seed=3)
    for _ in range(25):
        obs, *_ = env.step(1)
        vobs, *_ = vec.step(np.array([1]))
    np.testing.assert_array_equal(obs["route"], vobs["route"][0])
    assert abs(obs["route"][-1]) > 0.0  # turning left the path ahead swings right of the robot


def test_route_is_off_by_default_and_unknown_keys_fail():
    obs, _ = gym.make("VisNav-Straight-v0", width=32, height=32).reset(seed=0)
    assert set(obs) == {"rgb", "depth", "state"}
    with pytest.raises(ConfigError, match="routes"):
        gym.make("VisNav-Straight-v0", observation_keys=("rgb", "routes"))
