"""``stuck_timeout_s``: episodes end once the robot has stood still for that long."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import visnav  # noqa: F401
from visnav.algos.envs import make_vector_env
from visnav.config import ConfigError
from visnav.envs.stuck import STOPPED_SPEED, StuckMonitor
from visnav.sim.robot import BRAKE_ACTION

EMPTY = {"width": 16, "height": 16, "n_static": 0, "n_dynamic": 0}


@settings(max_examples=50, deadline=None)
@given(speeds=st.lists(st.sampled_from([0.0, 0.01, 0.5, 2.0]), min_size=1, max_size=40), limit=st.integers(1, 6))
def test_monitor_fires_after_limit_consecutive_still_decisions(speeds, limit):
    monitor = StuckMonitor(1, limit / 15.0, 15.0)
    assert monitor.limit == limit
    run = 0
    for v in speeds:
        run = run + 1 if v < STOPPED_SPEED else 0
        assert bool(monitor.update(np.array([v]))[0]) == (run >= limit)


def test_braking_robot_is_cut_after_the_timeout_and_reported_as_stuck():
    env = gym.make("VisNav-Straight-v0", stuck_timeout_s=1.0, **EMPTY)
    env.reset(seed=0)
    for step in range(1, 100):  # noqa: B007 (the step count is checked after the loop)
        _, _, terminated, truncated, info = env.step(BRAKE_ACTION)
        if truncated:
            break
    assert not terminated and info["stuck"] and info["timeout"]
    assert step == 15  # 1 s at 15 decisions per second, counted from the first decision at rest
    env.reset(seed=1)
    _, _, _, truncated, info = env.step(0)  # the counter restarted with the episode
    assert not truncated and not info["stuck"]


def test_driving_robot_is_never_cut_and_vector_env_agrees():
    env = gym.make("VisNav-Straight-v0", stuck_timeout_s=0.5, **EMPTY)
    env.reset(seed=0)
    for _ in range(60):
        _, _, terminated, truncated, info = env.step(0)
        assert not truncated and not info["stuck"]
    vec = make_vector_env("VisNav-Straight-v0", 2, {"stuck_timeout_s": 0.5, **EMPTY})
    vec.reset(seed=0)
    for step in range(1, 30):  # noqa: B007
        _, _, terminated, truncated, info = vec.step(np.array([0, BRAKE_ACTION]))
        if truncated[1]:
            break
    assert step == 8 and not truncated[0] and info["stuck"][1]
    assert info["final_info"][1]["stuck"] and info["final_info"][1]["timeout"]


def test_off_by_default_and_bad_values_rejected():
    env = gym.make("VisNav-Straight-v0", **EMPTY)
    env.reset(seed=0)
    assert "stuck" not in env.step(BRAKE_ACTION)[4]
    with pytest.raises(ConfigError, match="stuck_timeout_s"):
        gym.make("VisNav-Straight-v0", stuck_timeout_s=0.0)
