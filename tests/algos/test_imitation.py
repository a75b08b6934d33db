"""The planner-labelled warm start of improved-reinforce (visnav.algos.imitation)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.algos.conftest import FAST_ENV, metric
from visnav.algos.envs import make_vector_env
from visnav.algos.imitation import (
    ImitationConfig,
    LabelledBuffer,
    PhotometricJitter,
    PlannerTargets,
    imitation_loss,
    soft_targets,
)
from visnav.config import ConfigError
from visnav.planner import ClassicalPlanner
from visnav.train import train


def _batch(values: list[int]) -> dict[str, np.ndarray]:
    v = np.asarray(values)
    return {"rgb": np.repeat(v.astype(np.uint8)[:, None, None, None], 3, axis=1),
            "state": v.astype(np.float32)[:, None]}


def _onehot(values: list[int], n: int = 8) -> np.ndarray:
    return np.eye(n, dtype=np.float32)[values]


def test_buffer_overwrites_the_oldest_states_and_keeps_targets_aligned():
    buf = LabelledBuffer(5, _batch([0, 0]), n_actions=8)
    buf.add(_batch([1, 2, 3]), _onehot([1, 2, 3]))
    assert buf.size == 3
    buf.add(_batch([4, 5, 6, 7]), _onehot([4, 5, 6, 7]))
    assert buf.size == 5
    assert sorted(buf.targets.argmax(1).tolist()) == [3, 4, 5, 6, 7]  # 1 and 2 were overwritten
    obs, targets = buf.sample(64, np.random.default_rng(0))
    assert obs["rgb"].dtype == torch.uint8 and obs["rgb"].shape == (5, 3, 1, 1)
    # every sampled state carries its own target
    labels = targets.argmax(1).numpy()
    np.testing.assert_array_equal(obs["state"][:, 0].numpy().astype(int), labels)
    np.testing.assert_array_equal(obs["rgb"][:, 0, 0, 0].numpy().astype(int), labels)


def test_soft_targets_rank_actions_by_cost():
    costs = np.array([[0.0, 0.05, 1.0, 1000.0, 0.0, 3.0], [5.0, 5.0, 5.0, 5.0, 5.0, 5.0]])
    t = soft_targets(costs, 0.1)
    np.testing.assert_allclose(t.sum(1), 1.0, rtol=1e-6)
    np.testing.assert_allclose(t[0, 1] / t[0, 0], np.exp(-0.5), rtol=1e-5)  # a near-tie keeps mass
    assert t[0, 3] == 0.0 and t[0, 0] == t[0, 4]  # a predicted collision gets none; equal costs, equal mass
    np.testing.assert_allclose(t[1], 1 / 6, rtol=1e-6)  # all equal: uniform
    assert np.argmax(soft_targets(costs, 10.0)[0]) in (0, 4) and soft_targets(costs, 10.0)[0, 3] < 1e-20


def test_imitation_loss_is_the_cross_entropy_to_the_targets():
    logits = torch.tensor([[2.0, 0.0, -1.0], [0.0, 0.0, 0.0]])
    targets = torch.tensor([[1.0, 0.0, 0.0], [0.2, 0.3, 0.5]])
    log_p = torch.log_softmax(logits, 1)
    expected = -(log_p[0, 0] + (targets[1] * log_p[1]).sum()) / 2
    torch.testing.assert_close(imitation_loss(logits, targets), expected)
    # a one-hot target on the arg-max of confident logits costs almost nothing
    assert imitation_loss(torch.tensor([[20.0, 0.0, 0.0]]), torch.tensor([[1.0, 0.0, 0.0]])) < 1e-6


def test_planner_targets_peak_at_the_action_of_a_planner_driving_the_same_instance():
    envs = make_vector_env("VisNav-Curve-v0", 3, FAST_ENV)
    envs.reset(seed=3)
    labels_of = PlannerTargets(envs, temperature=0.15)
    reference = ClassicalPlanner()
    reference.reset(envs.sim, 1)
    spread = []
    for _ in range(40):
        actions, targets = labels_of()
        assert actions.shape == (3,) and actions.dtype == np.int64
        assert actions[1] == reference.act(envs.sim, 1)
        assert targets.shape == (3, 6) and np.allclose(targets.sum(1), 1.0, rtol=1e-5)
        # the planner's choice is its cheapest action, so it gets the largest share (ties aside)
        np.testing.assert_allclose(targets[np.arange(3), actions], targets.max(1), rtol=1e-6)
        spread.append((targets > 0.05).sum(1))
        envs.step(actions)
    assert np.mean(spread) > 1.2  # near-ties share the mass: not one-hot


def test_planner_targets_need_the_native_vector_env():
    envs = make_vector_env("VisNav-Straight-v0", 2, FAST_ENV, vectorization="sync")
    with pytest.raises(ConfigError, match="native vectorization"):
        PlannerTargets(envs, 0.15)


def _rgbd_batch(n: int = 64) -> dict[str, torch.Tensor]:
    gen = torch.Generator().manual_seed(0)
    return {"rgb": torch.randint(40, 200, (n, 3, 8, 8), dtype=torch.uint8, generator=gen),
            "depth": torch.randint(0, 256, (n, 1, 8, 8), dtype=torch.uint8, generator=gen),
            "state": torch.randn(n, 8, generator=gen)}


def test_jitter_changes_only_the_colour_image_within_its_factor_range():
    obs = _rgbd_batch()
    out = PhotometricJitter(0.6)(obs, np.random.default_rng(0))
    assert out["rgb"].dtype == torch.uint8 and out["rgb"].shape == obs["rgb"].shape
    assert out["depth"] is obs["depth"] and out["state"] is obs["state"]
    ratio = out["rgb"].float().mean(dim=(1, 2, 3)) / obs["rgb"].float().mean(dim=(1, 2, 3))
    # brightness × channel gain lie in exp(±0.8); clipping at 255 only lowers bright samples
    assert ratio.min() > np.exp(-0.8) - 0.02 and ratio.max() < np.exp(0.8) + 0.02
    assert ratio.std() > 0.15  # factors differ from sample to sample
    same = PhotometricJitter(0.6)(obs, np.random.default_rng(0))
    assert torch.equal(same["rgb"], out["rgb"])  # the run's generator makes it reproducible


def test_jitter_dropout_makes_flat_grey_images_and_off_is_the_identity():
    obs = _rgbd_batch(400)
    out = PhotometricJitter(0.0, dropout=0.25)(obs, np.random.default_rng(1))
    flat = (out["rgb"].flatten(1).float().std(dim=1) == 0)
    assert 0.17 < flat.float().mean() < 0.33
    mean = obs["rgb"].float().mean(dim=(1, 2, 3))
    np.testing.assert_allclose(out["rgb"][flat][:, 0, 0, 0].float(), mean[flat].round(), atol=0.51)
    assert torch.equal(out["rgb"][~flat], obs["rgb"][~flat])  # strength 0: kept samples are untouched
    rng = np.random.default_rng(2)
    state = rng.bit_generator.state
    assert PhotometricJitter(0.0, 0.0)(obs, rng) is obs and rng.bit_generator.state == state  # off: no draws


def test_training_jitters_every_replayed_minibatch_and_anchors_after_the_warm_start(tmp_path, monkeypatch):
    seen = []
    original = PhotometricJitter.__call__

    def spy(self, obs, rng):
        out = original(self, obs, rng)
        seen.append((len(obs["rgb"]), torch.equal(out["rgb"], obs["rgb"])))
        return out

    monkeypatch.setattr(PhotometricJitter, "__call__", spy)
    out = tmp_path / "run"
    train("improved-reinforce", out, env_id="VisNav-Curve-v0", env_kwargs=FAST_ENV, total_steps=640,
          num_envs=8, imitation_steps=480, imitation_updates=2, imitation_batch_size=32, imitation_augment=0.5,
          imitation_anchor_coef=1.0, eval_every=0, eval_episodes=2, seed=0, progress=False, checkpoint_every=0,
          log_every=40)
    # 640 steps = 16 updates of 5 × 8 states: 12 imitating (2 replayed batches each), 4 anchored (1 each)
    assert len(seen) == 12 * 2 + 4
    assert all(n == 32 for n, _ in seen[2:]) and not any(unchanged for _, unchanged in seen)
    # while imitating the actor's loss is the imitation loss; afterwards the policy gradient's is not
    imitation = dict(metric(out, "losses/imitation_loss"))
    policy = dict(metric(out, "losses/policy_loss"))
    assert all(np.isclose(policy[s], imitation[s], rtol=1e-5) for s in policy if s <= 480)
    assert not any(np.isclose(policy[s], imitation[s], rtol=1e-3) for s in policy if s > 480)


def test_no_anchor_and_no_replay_when_turned_off(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(LabelledBuffer, "sample", lambda self, n, rng: calls.append(n))
    train("improved-reinforce", tmp_path / "run", env_id="VisNav-Curve-v0", env_kwargs=FAST_ENV, total_steps=320,
          num_envs=8, imitation_steps=160, imitation_updates=0, imitation_anchor_coef=0.0, eval_every=0,
          eval_episodes=2, seed=0, progress=False, checkpoint_every=0)
    assert calls == []


@pytest.mark.parametrize(("key", "value"), [("imitation_temperature", 0.0), ("imitation_rgb_dropout", 1.5),
                                            ("imitation_augment", -0.1), ("imitation_steps", -1),
                                            ("imitation_anchor_coef", -1.0), ("imitation_batch_size", 0),
                                            ("imitation_buffer", 0), ("imitation_updates", -1)])
def test_warm_start_options_are_checked(key, value):
    with pytest.raises(ConfigError, match=key):
        ImitationConfig(**{key: value}).check_imitation()
    with pytest.raises(ConfigError, match=key):
        train("improved-reinforce", "/nonexistent/never", **{key: value})


@pytest.mark.slow
def test_warm_start_fits_the_planners_soft_targets(tmp_path):
    # Guards that the warm start teaches the actor: the learner drives every decision and the planner only
    # labels. The measure is the cross-entropy to the soft targets against ln 6, the cross-entropy of a policy
    # that knows nothing (uniform): it is the targets' entropy plus the KL divergence, and the targets' entropy
    # is the same for every learner on the same states. An untrained actor's start is not a reference: its KL
    # ranges from 0.2 to 2.4 nats with the seed (seeds 1-8, 2026-12-19), so "the loss fell" passed or failed by
    # seed. After 6,000 steps every seed tried ends at 1.67-1.69 (uniform: 1.79).
    out = tmp_path / "run"
    train("improved-reinforce", out, env_id="VisNav-Curve-v0", env_kwargs=FAST_ENV, total_steps=6_000,
          num_envs=8, learning_rate=1e-3, reward_scale=0.01, imitation_steps=6_000, imitation_batch_size=64,
          epsilon_start=0.0, epsilon_end=0.0, eval_every=0, eval_episodes=4, seed=2, progress=False,
          checkpoint_every=0, log_every=40)
    cross_entropy = [v for _, v in metric(out, "losses/imitation_loss")]
    assert len(cross_entropy) >= 6_000 // 40  # every update of the run imitated
    assert np.mean(cross_entropy[-10:]) < np.log(6) - 0.05
