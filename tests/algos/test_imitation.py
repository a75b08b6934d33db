"""Planner-labelled imitation (the DAgger-style warm start of improved-reinforce)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.algos.conftest import FAST_ENV, metric
from visnav.algos.envs import make_vector_env
from visnav.algos.imitation import ExpertLabeller, LabelledBuffer
from visnav.algos.planner import ClassicalPlanner
from visnav.config import ConfigError
from visnav.train import train


def _batch(values: list[int]) -> dict[str, np.ndarray]:
    v = np.asarray(values)
    return {"rgb": np.repeat(v.astype(np.uint8)[:, None, None, None], 3, axis=1),
            "state": v.astype(np.float32)[:, None]}


def test_buffer_overwrites_the_oldest_states_and_keeps_labels_aligned():
    buf = LabelledBuffer(5, _batch([0, 0]))
    buf.add(_batch([1, 2, 3]), np.array([1, 2, 3]))
    assert buf.size == 3
    buf.add(_batch([4, 5, 6, 7]), np.array([4, 5, 6, 7]))
    assert buf.size == 5
    assert sorted(buf.actions.tolist()) == [3, 4, 5, 6, 7]  # 1 and 2 were overwritten
    obs, labels = buf.sample(64, np.random.default_rng(0))
    assert obs["rgb"].dtype.is_floating_point is False and obs["rgb"].shape == (5, 3, 1, 1)
    # every sampled state carries its own label
    np.testing.assert_array_equal(obs["state"][:, 0].numpy().astype(int), labels.numpy())
    np.testing.assert_array_equal(obs["rgb"][:, 0, 0, 0].numpy().astype(int), labels.numpy())


def test_buffer_rejects_zero_capacity():
    with pytest.raises(ConfigError, match="imitation_buffer"):
        LabelledBuffer(0, _batch([0]))


def test_labeller_matches_a_planner_driving_the_same_instance():
    envs = make_vector_env("VisNav-Straight-v0", 2, FAST_ENV)
    envs.reset(seed=5)
    labeller = ExpertLabeller(envs)
    reference = ClassicalPlanner()
    reference.reset(envs.sim, 1)
    for _ in range(30):
        labels = labeller()
        assert labels.shape == (2,) and labels.dtype == np.int64
        assert labels[1] == reference.act(envs.sim, 1)
        envs.step(labels)


def test_labeller_needs_the_native_vector_env():
    envs = make_vector_env("CartPole-v1", 2)
    with pytest.raises(ConfigError, match="native"):
        ExpertLabeller(envs)


def test_improved_reinforce_config_rejects_bad_mix():
    with pytest.raises(ConfigError, match="expert_mix_start"):
        train("improved-reinforce", "/nonexistent/never", expert_mix_start=1.5)


def test_warm_start_drives_with_the_planner_and_imitates_it(tmp_path):
    # β = 1 at the start (the planner drives) and falls; the actor's loss is the cross-entropy to the
    # planner's labels (no policy-gradient term) and falls as the actor learns them.
    out = tmp_path / "run"
    train("improved-reinforce", out, env_id="VisNav-Curve-v0", env_kwargs=FAST_ENV, total_steps=3_000,
          num_envs=8, learning_rate=1e-3, reward_scale=0.01, imitation_steps=3_000, expert_mix_start=1.0,
          imitation_updates=2, imitation_batch_size=64, epsilon_start=0.0, epsilon_end=0.0, eval_every=0,
          eval_episodes=4, seed=2, progress=False, checkpoint_every=0, log_every=40)
    imitation = [v for _, v in metric(out, "losses/imitation_loss")]
    policy = [v for _, v in metric(out, "losses/policy_loss")]
    np.testing.assert_allclose(policy, imitation, rtol=1e-5)  # imitation_coef 1: the actor loss is the CE
    assert np.mean(imitation[-3:]) < 0.9 * imitation[0]  # labels on curves stay partly ambiguous (docs)
    mix = [v for _, v in metric(out, "charts/expert_mix")]
    assert mix[0] > 0.9 and mix[-1] < 0.2  # β falls from 1 over the phase
