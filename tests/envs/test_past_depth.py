"""The optional ``past_depth`` observation: the depth frame of ``past_depth_lag`` decisions ago."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import visnav  # noqa: F401
from visnav.algos.envs import make_vector_env
from visnav.config import ConfigError
from visnav.envs.past_depth import PastDepth

KEYS = ("rgb", "depth", "state", "past_depth")


@settings(max_examples=60, deadline=None)
@given(lag=st.integers(1, 5), n=st.integers(1, 3), steps=st.integers(0, 12), restart_at=st.integers(1, 12),
       restarted=st.integers(0, 2))
def test_ring_returns_the_frame_of_lag_pushes_ago_since_the_episode_start(lag, n, steps, restart_at, restarted):
    ring = PastDepth(n, lag, (1, 2, 2))
    first = np.zeros((n, 1, 2, 2), dtype=np.uint8)
    np.testing.assert_array_equal(ring.start(np.arange(n), first), first)
    seen = [[0] for _ in range(n)]  # per instance: the frame values since its episode start
    for t in range(1, steps + 1):
        past = ring.push(np.full((n, 1, 2, 2), t, dtype=np.uint8))
        for i in range(n):
            expected = seen[i][-lag] if len(seen[i]) >= lag else seen[i][0]
            assert (past[i] == expected).all(), (t, i, expected, past[i])
            seen[i].append(t)
        if t == restart_at and restarted < n:
            fresh = np.full((1, 1, 2, 2), 100 + t, dtype=np.uint8)
            np.testing.assert_array_equal(ring.start(np.array([restarted]), fresh), fresh)
            seen[restarted] = [100 + t]


def test_single_and_vector_env_agree_and_lag_is_exact():
    kw = {"observation_keys": KEYS, "width": 32, "height": 32, "past_depth_lag": 3}
    env = gym.make("VisNav-Dense-v0", **kw)
    obs, _ = env.reset(seed=5)
    assert env.observation_space["past_depth"].contains(obs["past_depth"])
    np.testing.assert_array_equal(obs["past_depth"], obs["depth"])  # no motion seen at the start
    vec = make_vector_env("VisNav-Dense-v0", 1, kw)
    vobs, _ = vec.reset(seed=5)
    depths = [obs["depth"]]
    for _ in range(30):
        obs, *_ = env.step(0)
        vobs, *_ = vec.step(np.array([0]))
        np.testing.assert_array_equal(obs["past_depth"], vobs["past_depth"][0])
        np.testing.assert_array_equal(obs["past_depth"], depths[max(0, len(depths) - 3)])
        depths.append(obs["depth"])
    # driving forward for two seconds changes the view: the past frame differs from the present one
    assert (obs["past_depth"] != obs["depth"]).mean() > 0.05


def test_autoreset_starts_the_new_episode_with_its_own_first_frame():
    vec = make_vector_env("VisNav-Straight-v0", 2, {"observation_keys": KEYS, "width": 32, "height": 32,
                                                     "past_depth_lag": 2, "route_length": 10.0,
                                                     "n_static": 0, "n_dynamic": 0})
    vec.reset(seed=1)
    for _ in range(200):
        obs, _, term, trunc, info = vec.step(np.array([0, 0]))
        if (term | trunc).any():
            break
    done = np.flatnonzero(term | trunc)
    assert len(done) > 0
    for i in done:
        np.testing.assert_array_equal(obs["past_depth"][i], obs["depth"][i])
        # the final observation keeps the ended episode's lagged frame
        assert info["final_obs"][i]["past_depth"].shape == (1, 32, 32)


def test_bad_lag_is_rejected_with_its_name():
    with pytest.raises(ConfigError, match="past_depth_lag"):
        gym.make("VisNav-Straight-v0", observation_keys=KEYS, past_depth_lag=0)
