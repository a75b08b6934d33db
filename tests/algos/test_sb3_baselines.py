"""SB3 baselines: each runs a few hundred steps on VisNav-Straight-v0 and writes a loadable checkpoint."""

from __future__ import annotations

import pytest
from gymnasium import spaces

from tests.algos.conftest import FAST_ENV, metric
from visnav.algos.checkpoint import load_checkpoint
from visnav.algos.sb3_base import replay_bytes
from visnav.models import visnav_observation_space
from visnav.train import train

COMMON = dict(env_id="VisNav-Straight-v0", env_kwargs=FAST_ENV, total_steps=256, num_envs=4, eval_every=0,
              eval_episodes=2, progress=False, torch_threads=1, log_every=64)
OFF_POLICY = dict(buffer_size=2_000, learning_starts=64)
EXTRA = {"ppo": dict(n_steps=32), "transformer-ppo": dict(n_steps=32, encoder="transformer"),
         "sac": OFF_POLICY, "ddpg": OFF_POLICY, "dqn": dict(OFF_POLICY, target_update_interval=64)}


@pytest.mark.parametrize("algo", list(EXTRA))
def test_baseline_runs_and_checkpoints(algo, tmp_path):
    out = tmp_path / algo
    result = train(algo, out, **COMMON, **EXTRA[algo])
    assert result["step"] >= 256
    tensors, meta = load_checkpoint(out)
    assert meta["algo"] == algo and meta["step"] == result["step"]
    assert any(k.startswith("policy/") for k in tensors)
    assert any("optimizer" in k for k in tensors)  # optimizer moments are checkpointed too
    continuous = meta["config"]["env_kwargs"].get("action_mode") == "continuous"
    assert continuous == (algo in ("sac", "ddpg"))
    assert metric(out, "charts/SPS")
    names = {line.split(",")[2] for line in (out / "metrics.csv").read_text().splitlines()[1:]}
    assert any(name.startswith("losses/") for name in names), names  # SB3's train/* values are forwarded


def test_ppo_resume_continues_from_checkpoint(tmp_path):
    out = tmp_path / "ppo"
    train("ppo", out, **COMMON, **EXTRA["ppo"])
    result = train("ppo", out, resume=True, total_steps=512)
    assert result["resumed_from"] == 256 and result["step"] == 512


def test_replay_buffer_sizes():
    space = visnav_observation_space(64, 64, preprocessed=False)
    per_transition = 2 * (3 * 64 * 64 + 64 * 64 + 8 * 4) + 8 + 12  # obs + next obs, action, reward/done/timeout
    assert replay_bytes(space, spaces.Discrete(6), 100_000) == 100_000 * per_transition
    assert 3.2e9 < replay_bytes(space, spaces.Discrete(6), 100_000) < 3.4e9  # the documented 3.3 GB
    assert replay_bytes(space, spaces.Discrete(6), 1_000_000) > 24e9  # the paper's 1e6 does not fit in 24 GB


def test_oversized_buffer_is_refused(tmp_path):
    from visnav.config import ConfigError

    with pytest.raises(ConfigError, match="buffer_size"):
        train("dqn", tmp_path / "big", **{**COMMON, "env_kwargs": {}}, buffer_size=100_000_000)
