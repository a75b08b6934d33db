"""The optional ``flow`` observation: optical-flow motion features of the sensed colour frames."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import visnav  # noqa: F401
from visnav.algos.envs import make_vector_env
from visnav.envs.flow_features import FLOW_FEATURE_SCALE, flow_config_for
from visnav.envs.optical_flow import FlowConfig, FlowFeatureExtractor
from visnav.perception import PerceptionWrapper

KEYS = ("rgb", "depth", "state", "flow")


def regions(flow: np.ndarray) -> np.ndarray:
    """(9, 4) per-region features (mean flow x, y, divergence, inverse time-to-contact)."""
    return flow.reshape(-1, 4)


def test_single_and_vector_env_agree_and_match_the_perception_extractor():
    kw = {"observation_keys": KEYS, "n_dynamic": 2}
    env = gym.make("VisNav-Straight-v0", **kw)
    vec = make_vector_env("VisNav-Straight-v0", 1, kw)
    obs, _ = env.reset(seed=3)
    vobs, _ = vec.reset(seed=3)
    assert env.observation_space["flow"].shape == (36,)
    extractor = FlowFeatureExtractor(FlowConfig(fps=15.0))
    np.testing.assert_array_equal(obs["flow"], 0.0)  # no previous frame yet
    extractor(obs["rgb"])
    moved = 0.0
    for _ in range(60):
        obs, _, term, trunc, _ = env.step(0)
        vobs, *_ = vec.step(np.array([0]))
        np.testing.assert_array_equal(obs["flow"], vobs["flow"][0])
        expected = np.clip(regions(extractor(obs["rgb"])) / FLOW_FEATURE_SCALE, -10.0, 10.0).reshape(-1)
        np.testing.assert_allclose(obs["flow"], expected, rtol=1e-5, atol=1e-6)
        assert env.observation_space["flow"].contains(obs["flow"])
        moved = max(moved, float(np.abs(obs["flow"]).max()))
        assert not (term or trunc)
    assert moved > 0.5  # driving at speed, the features are of unit scale


@pytest.mark.parametrize(("action", "sign"), [(3, 1.0), (4, -1.0)])
def test_turning_moves_the_scene_sideways_in_every_column(action, sign):
    """A left turn sweeps the scene to the right of the image (positive x flow), a right turn to the left."""
    env = gym.make("VisNav-Straight-v0", observation_keys=KEYS, n_dynamic=0, n_static=0)
    env.reset(seed=1)
    for _ in range(20):  # up to speed
        env.step(0)
    flows = [env.step(action)[0]["flow"] for _ in range(6)]
    lateral = regions(np.mean(flows[2:], axis=0))[:, 0].reshape(3, 3)  # rows × columns of mean flow x
    assert np.all(sign * lateral.mean(axis=0) > 0.3), lateral


def test_driving_straight_ahead_expands_the_view():
    """Forward motion: the road close ahead (the lower image) expands and approaches (inverse TTC > 0), far
    more than the sky and the distance (the upper image), and nothing sweeps sideways."""
    env = gym.make("VisNav-Straight-v0", observation_keys=KEYS, n_dynamic=0, n_static=0)
    env.reset(seed=2)
    flows = [env.step(0)[0]["flow"] for _ in range(40)]
    rows = regions(np.mean(flows[20:], axis=0)).reshape(3, 3, 4).mean(axis=1)  # (row, feature)
    assert rows[2, 3] > 0.5 and rows[2, 2] > 0.5, rows
    assert abs(rows[0, 3]) < 0.2 and abs(rows[0, 2]) < 0.2, rows
    assert abs(rows[:, 0].mean()) < 0.5, rows


def test_vector_env_restarts_flow_at_each_new_episode():
    vec = make_vector_env("VisNav-Dense-v0", 2, {"observation_keys": KEYS, "n_dynamic": 0})
    obs, _ = vec.reset(seed=0)
    np.testing.assert_array_equal(obs["flow"], 0.0)
    for _ in range(400):  # driving straight ends on a wall after ~6 s
        obs, _, term, trunc, _ = vec.step(np.array([0, 5]))
        done = term | trunc
        if done[0]:
            np.testing.assert_array_equal(obs["flow"][0], 0.0)
            break
    else:
        pytest.fail("the straight-driving instance never ended")


def test_flow_config_follows_the_decision_rate_and_pipeline_refuses_a_second_flow():
    env = gym.make("VisNav-Straight-v0", observation_keys=KEYS, robot={"decision_hz": 10.0, "physics_hz": 30.0})
    assert flow_config_for(env.unwrapped.cfg).fps == 10.0
    with pytest.raises(ValueError, match="already has a 'flow' key"):
        PerceptionWrapper(env, flow=FlowConfig())
