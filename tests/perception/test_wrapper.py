"""The Gymnasium wrapper: spaces match the observations it produces, state is per episode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from perception_fakes import FakeVisnavEnv

from visnav.perception import FlowConfig, PerceptionWrapper


def test_wrapper_spaces_contain_observations_with_all_options():
    env = PerceptionWrapper(FakeVisnavEnv(), flow=True, history=3)
    space = env.observation_space
    assert env.pipeline.preprocessor._undistorter is not None  # camera found on the env
    assert space["rgb"].dtype == np.float32 and space["rgb"].shape == (3, 64, 64)
    assert space["flow"].shape == (FlowConfig().feature_dim,)
    assert space["rgb_history"].shape == (9, 64, 64) and space["depth_history"].shape == (3, 64, 64)
    obs, _ = env.reset(seed=0)
    assert space.contains(obs)
    for _ in range(3):
        obs, *_ = env.step(0)
        assert space.contains(obs)
    assert set(obs) == {"rgb", "depth", "state", "flow", "rgb_history", "depth_history"}


def test_history_restarts_at_reset_and_is_ordered_oldest_first():
    env = PerceptionWrapper(FakeVisnavEnv(), history=2)
    first, _ = env.reset(seed=1)
    np.testing.assert_array_equal(first["rgb_history"][:3], first["rgb_history"][3:])
    second, *_ = env.step(0)
    np.testing.assert_array_equal(second["rgb_history"][:3], first["rgb"])
    np.testing.assert_array_equal(second["rgb_history"][3:], second["rgb"])
    again, _ = env.reset(seed=2)
    np.testing.assert_array_equal(again["rgb_history"][:3], again["rgb"])


def test_flow_is_zero_on_the_first_frame_of_each_episode():
    env = PerceptionWrapper(FakeVisnavEnv(), flow=True)
    obs, _ = env.reset(seed=0)
    assert np.all(obs["flow"] == 0)
    obs, *_ = env.step(0)
    assert np.any(obs["flow"] != 0)
    obs, _ = env.reset(seed=0)
    assert np.all(obs["flow"] == 0)


# The checker warns about wrapped envs and the state's infinite bounds (the fake env's, by design).
@pytest.mark.filterwarnings("ignore::UserWarning")
def test_default_wrapper_passes_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(PerceptionWrapper(FakeVisnavEnv()), skip_render_check=True)


def test_wrapper_on_the_real_visnav_env_with_lens_distortion():
    import visnav  # noqa: F401  (registers the env IDs)

    try:
        raw_env = gym.make("VisNav-Dense-v0", k1=-0.2)
    except Exception as exc:  # the env is developed in parallel; its kwargs may differ
        pytest.skip(f"VisNav-Dense-v0 unavailable: {exc}")
    env = PerceptionWrapper(raw_env, flow=True, history=2)
    assert env.pipeline.preprocessor._undistorter is not None
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(0)
