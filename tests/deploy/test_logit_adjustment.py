"""``visnav debias``: post-hoc logit adjustment folded into the actor's output bias."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from safetensors import safe_open

from visnav.agents import load_agent
from visnav.algos.checkpoint import CheckpointError
from visnav.cli import main
from visnav.deploy import logit_adjustment as LA


def _observations(n: int, seed: int = 0) -> list[dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [{"rgb": rng.integers(0, 256, (3, 32, 32), dtype=np.uint8),
             "depth": rng.integers(0, 256, (1, 32, 32), dtype=np.uint8),
             "state": rng.standard_normal(8).astype(np.float32)} for _ in range(n)]


def test_adjustment_penalises_the_common_actions_and_keeps_the_mean():
    prior = np.array([0.4, 0.2, 0.2, 0.1, 0.05, 0.05])
    shift = LA.adjustment(prior, 0.5)
    assert shift.mean() == pytest.approx(0.0, abs=1e-6)
    assert np.argsort(shift).tolist()[:1] == [0] and shift[4] == pytest.approx(shift[5])
    # the gap between two actions is tau times their log-odds under the prior
    assert shift[3] - shift[0] == pytest.approx(0.5 * np.log(4.0), rel=1e-5)
    assert np.allclose(LA.adjustment(prior, 0.0), 0.0)


def test_adjusted_checkpoint_drives_the_shifted_logits(straight_checkpoint, tmp_path):
    summary = LA.adjust_checkpoint(straight_checkpoint, tmp_path / "adj", [0.5], episodes=2)
    assert set(summary["train_success"]) == {"0", "0.5"} and summary["tau"] == 0.5  # no tau 0 to test against
    assert summary["p_value_vs_0"] is None
    prior = np.array(summary["prior"])
    assert prior.shape == (6,) and prior.sum() == pytest.approx(1.0, abs=1e-5) and (prior > 0).all()
    original, adjusted = load_agent(straight_checkpoint), load_agent(summary["checkpoint"])
    shift = LA.adjustment(prior, summary["tau"])
    for obs in _observations(4):
        np.testing.assert_allclose(adjusted.logits(obs), original.logits(obs) + shift, atol=1e-5)
    meta = json.loads(Path(summary["checkpoint"]).with_suffix(".json").read_text())
    assert meta["logit_adjustment"]["tau"] == summary["tau"]
    with safe_open(summary["checkpoint"], "pt") as f:  # the policy only: an adjusted checkpoint is not resumable
        assert all(k.startswith("policy/") for k in f.keys())
    with pytest.raises(CheckpointError, match="already logit-adjusted"):
        LA.adjust_checkpoint(summary["checkpoint"], tmp_path / "twice", [0.5], episodes=2)


def _fake_episodes(monkeypatch, prior, successes):
    """greedy_success replaced: tau -> that many of 100 scenarios succeed (the first ones)."""

    def fake(policy, env_id, env_kwargs, episodes, shift=None):
        assert env_kwargs.get("split") is None  # the straight env has no split; the suite's would be "train"
        tau = 0.0 if shift is None else next(t for t in successes if np.allclose(shift, LA.adjustment(prior, t)))
        return np.arange(100) < successes[tau], prior

    monkeypatch.setattr(LA, "greedy_success", fake)


def test_the_most_successful_tau_is_kept_and_ties_go_to_the_smaller(straight_checkpoint, tmp_path, monkeypatch):
    prior = np.array([0.5, 0.1, 0.1, 0.1, 0.1, 0.1])
    _fake_episodes(monkeypatch, prior, {0.0: 70, 0.25: 80, 0.5: 80, 0.75: 60})
    summary = LA.adjust_checkpoint(straight_checkpoint, tmp_path / "a", [0.75, 0.5, 0.25, 0.0], episodes=100)
    assert summary["tau"] == 0.25 and summary["train_success"] == {"0": 0.7, "0.25": 0.8, "0.5": 0.8, "0.75": 0.6}
    assert summary["p_value_vs_0"] == pytest.approx(2 * 0.5 ** 10)  # 10 scenarios won, none lost
    # without 0 among the candidates the best listed one is applied even if it does worse than none
    assert LA.adjust_checkpoint(straight_checkpoint, tmp_path / "b", [0.75], episodes=100)["tau"] == 0.75


def test_a_gain_within_noise_keeps_the_policy_unchanged(straight_checkpoint, tmp_path, monkeypatch):
    prior = np.array([0.5, 0.1, 0.1, 0.1, 0.1, 0.1])
    _fake_episodes(monkeypatch, prior, {0.0: 70, 0.5: 73})  # 3 more of 100: p = 0.25
    summary = LA.adjust_checkpoint(straight_checkpoint, tmp_path / "a", [0.0, 0.5], episodes=100)
    assert summary["tau"] == 0.0 and summary["p_value_vs_0"] == pytest.approx(0.25)
    original, adjusted = load_agent(straight_checkpoint), load_agent(summary["checkpoint"])
    for obs in _observations(2):
        np.testing.assert_allclose(adjusted.logits(obs), original.logits(obs), atol=1e-6)


def test_suite_prior_comes_from_the_training_split(monkeypatch, straight_checkpoint, tmp_path):
    seen = []

    def fake(policy, env_id, env_kwargs, episodes, shift=None):
        seen.append((env_id, env_kwargs.get("split")))
        return np.arange(3) < 2, np.full(6, 1 / 6)

    real_load = LA.load_checkpoint

    def as_suite(path, *rest):
        tensors, meta = real_load(path, *rest)
        meta["config"] = {**meta["config"], "env_id": LA.SUITE_ENV, "env_kwargs": {"split": "test"}}
        return tensors, meta

    monkeypatch.setattr(LA, "greedy_success", fake)
    monkeypatch.setattr(LA, "load_checkpoint", as_suite)
    LA.adjust_checkpoint(straight_checkpoint, tmp_path / "s", [0.0, 0.5], episodes=3)
    assert seen == [(LA.SUITE_ENV, "train")] * 2


def test_continuous_policies_are_refused(straight_checkpoint, tmp_path, monkeypatch):
    real_load = LA.load_checkpoint

    def continuous(path, *rest):
        tensors, meta = real_load(path, *rest)
        meta["config"] = {**meta["config"], "env_kwargs": {"action_mode": "continuous"}}
        return tensors, meta

    monkeypatch.setattr(LA, "load_checkpoint", continuous)
    with pytest.raises(ValueError, match="discrete actions"):
        LA.adjust_checkpoint(straight_checkpoint, tmp_path / "c", [0.5], episodes=2)


def test_cli_debias_errors_are_one_line(straight_checkpoint, tmp_path, capsys):
    for args in (["--tau", "-1"], ["--tau", "x"], ["--episodes", "0"], ["--alpha", "1"]):
        capsys.readouterr()
        assert main(["debias", "--checkpoint", str(straight_checkpoint), "--out", str(tmp_path / "o"), *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and args[0] in err[0]
    assert main(["debias", "--checkpoint", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    assert "not found" in capsys.readouterr().err
    ckpt_folder = straight_checkpoint / "checkpoints"
    for out in (straight_checkpoint, ckpt_folder):  # writing into the source's folder would replace it
        assert main(["debias", "--checkpoint", str(straight_checkpoint), "--out", str(out)]) == 2
        assert "overwrite" in capsys.readouterr().err
