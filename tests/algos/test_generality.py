"""Third-party envs (``module:EnvId``; image Box, Dict, vector Box), vectorization modes, episode statistics."""

from __future__ import annotations

import numpy as np
import pytest

from tests.algos.conftest import metric
from visnav.algos.envs import finished_episodes, make_vector_env, resolve_env_id
from visnav.config import ConfigError
from visnav.train import train

FAST = dict(num_envs=8, eval_episodes=8, eval_every=0, progress=False, torch_threads=1, checkpoint_every=0)


def test_improved_reinforce_learns_third_party_image_and_dict_envs(tmp_path):
    # Contextual bandits: γ = 0.5 keeps the returns' variance low.
    image = train("improved-reinforce", tmp_path / "image", env_id="tests.algos.toy_envs:ToyImage-v0",
                  total_steps=6_000, learning_rate=1e-3, gamma=0.5, epsilon_start=0.05, epsilon_end=0.0, **FAST)
    assert image["eval"]["success_rate"] == 1.0  # all 8 answers right in each of 8 greedy episodes (chance: 1/4)
    vec = train("improved-reinforce", tmp_path / "dict", env_id="tests.algos.toy_envs:ToyDict-v0",
                total_steps=6_000, learning_rate=1e-3, gamma=0.5, epsilon_start=0.05, epsilon_end=0.0, **FAST)
    assert vec["eval"]["episodic_return"] >= 7.5  # of 8 (chance: 4)


def test_reinforce_learns_image_env_and_stops_when_stable(tmp_path):
    out = tmp_path / "run"
    result = train("reinforce", out, env_id="tests.algos.toy_envs:ToyImage-v0", total_steps=30_000,
                   learning_rate=1e-3, gamma=0.5, stability_window=5, **FAST)
    assert result["stop_reason"] == "test success stable"
    assert result["eval"]["success_rate"] == 1.0 and result["step"] < 30_000
    tests = metric(out, "eval/episodic_return")
    assert tests[0][1] < 4.0 and [v for _, v in tests[-5:]] == [8.0] * 5  # learned, then five equal tests


def test_reinforce_other_stopping_rules(tmp_path):
    common = dict(env_id="CartPole-v1", total_steps=20_000, **FAST)
    result = train("reinforce", tmp_path / "a", max_iterations=3, **common)
    assert (result["stop_reason"], result["iterations"]) == ("max iterations", 3)
    result = train("reinforce", tmp_path / "b", min_grad_norm=1e9, **common)
    assert (result["stop_reason"], result["iterations"]) == ("gradient norm", 1)


def test_reinforce_returns_and_schedule():
    from visnav.algos.reinforce import cosine_lr, discounted_returns

    assert np.allclose(discounted_returns(np.array([1.0, 0.0, 2.0]), 0.5), [1.5, 1.0, 2.0])
    assert cosine_lr(1e-4, 1e-5, 0.0) == pytest.approx(1e-4)
    assert cosine_lr(1e-4, 1e-5, 0.5) == pytest.approx(5.5e-5)
    assert cosine_lr(1e-4, 1e-5, 1.0) == pytest.approx(1e-5)


def test_async_vector_env_trains(tmp_path):
    result = train("improved-reinforce", tmp_path / "run", env_id="CartPole-v1", total_steps=400,
                   **{**FAST, "num_envs": 2}, vectorization="async")
    assert result["step"] == 400


def test_env_ids_and_errors():
    assert resolve_env_id("tests.algos.toy_envs:ToyDict-v0") == "ToyDict-v0"
    with pytest.raises(ConfigError, match="cannot import"):
        resolve_env_id("no_such_module_xyz:Env-v0")
    with pytest.raises(ConfigError, match="not a registered"):
        resolve_env_id("Nope-v0")
    with pytest.raises(ConfigError, match="native"):
        make_vector_env("CartPole-v1", 2, vectorization="native")


@pytest.mark.parametrize("env_id", ["VisNav-Straight-v0", "tests.algos.toy_envs:ToyImage-v0"])
def test_finished_episodes_reads_both_final_info_layouts(env_id):
    env = make_vector_env(env_id, 3, {"width": 16, "height": 16} if env_id.startswith("VisNav") else {})
    env.reset(seed=0)
    returns = np.zeros(3)
    seen = []
    for _ in range(2_000):
        _, reward, _, _, info = env.step(np.zeros(3, dtype=np.int64))
        returns += reward
        for i, ret, length, success in finished_episodes(info):
            seen.append((ret, returns[i], length, success))
            returns[i] = 0.0
        if len(seen) >= 3:
            break
    assert len(seen) >= 3
    for ret, summed, length, success in seen:
        assert ret == pytest.approx(summed) and length > 0 and isinstance(success, bool)
