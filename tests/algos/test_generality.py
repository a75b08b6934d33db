"""Third-party envs (``module:EnvId``; every kind of Box and Dict, every learner), vectorization modes, episode
statistics."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import visnav
from tests.algos.conftest import cli, metric
from tests.algos.toy_envs import KINDS
from visnav.algos.envs import finished_episodes, make_vector_env, resolve_env_id
from visnav.config import ConfigError
from visnav.train import train

FAST = dict(num_envs=8, eval_episodes=8, eval_every=0, progress=False, torch_threads=1, checkpoint_every=0)


def test_improved_reinforce_learns_third_party_image_and_dict_envs(tmp_path):
    # Contextual bandits: γ = 0.5 keeps the returns' variance low.
    image = train("improved-reinforce", tmp_path / "image", env_id="tests.algos.toy_envs:ToyImage-v0",
                  total_steps=6_000, learning_rate=1e-3, gamma=0.5, epsilon_start=0.05, epsilon_end=0.0, **FAST)
    assert image["eval"]["success_rate"] == 100.0  # all 8 answers right in each of 8 greedy episodes (chance: 1/4)
    vec = train("improved-reinforce", tmp_path / "dict", env_id="tests.algos.toy_envs:ToyDict-v0",
                total_steps=6_000, learning_rate=1e-3, gamma=0.5, epsilon_start=0.05, epsilon_end=0.0, **FAST)
    assert vec["eval"]["episodic_return"] >= 7.5  # of 8 (chance: 4)


def test_reinforce_learns_image_env_and_stops_when_stable(tmp_path):
    out = tmp_path / "run"
    result = train("reinforce", out, env_id="tests.algos.toy_envs:ToyImage-v0", total_steps=30_000,
                   learning_rate=1e-3, gamma=0.5, stability_window=5, **FAST)
    assert result["stop_reason"] == "test success stable"
    assert result["eval"]["success_rate"] == 100.0 and result["step"] < 30_000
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


SB3_SHORT = {"ppo": dict(n_steps=32, n_epochs=1), "transformer-ppo": dict(n_steps=32, n_epochs=1),
             "dqn": dict(buffer_size=500, learning_starts=32), "sac": dict(buffer_size=500, learning_starts=32),
             "ddpg": dict(buffer_size=500, learning_starts=32)}
LEARNERS = {"improved-reinforce": {}, "reinforce": {}, **SB3_SHORT}


def _layouts(agent):
    """The observation layouts of an agent's network(s): the actor-critic's, or every SB3 features extractor's."""
    from visnav.models.sb3 import VisnavFeaturesExtractor

    if hasattr(agent.policy, "layout"):
        return [agent.policy.layout]
    return [m.layout for m in agent.policy.modules() if isinstance(m, VisnavFeaturesExtractor)]


def _return(agent, kind, continuous=False, episodes=8):
    env = gym.make("ToyKinds-v0", kind=kind, continuous=continuous)
    total = 0.0
    for episode in range(episodes):
        obs, _ = env.reset(seed=5_000 + episode)
        done = False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(agent.act(obs))
            total += reward
            done = terminated or truncated
    return total / episodes


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("algo", list(LEARNERS))
def test_every_learner_takes_every_kind_of_box(algo, kind, tmp_path):
    # The layout each learner builds for the env (image → the encoder, the rest → the vector), in training
    # and in the agent load_agent rebuilds from the checkpoint, which then acts on the env's observations.
    continuous = algo in ("sac", "ddpg")
    out = tmp_path / "run"
    result = train(algo, out, env_id="tests.algos.toy_envs:ToyKinds-v0",
                   env_kwargs={"kind": kind, "continuous": continuous}, total_steps=256, **FAST, **LEARNERS[algo])
    assert result["step"] >= 256 and np.isfinite(result["eval"]["episodic_return"])
    agent = visnav.load_agent(out, trust_env_module=True)  # the toy envs' module is this suite's own
    _, image_shape, vector_dim = KINDS[kind]
    layouts = _layouts(agent)
    assert layouts and all((lay.image_shape, lay.vector_dim) == (image_shape, vector_dim) for lay in layouts)
    env = gym.make("ToyKinds-v0", kind=kind, continuous=continuous)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        action = agent.act(obs)
        assert env.action_space.contains(action)
        obs, *_ = env.step(action)


def test_improved_reinforce_learns_a_float_table(tmp_path):
    # The case: a 5 vehicles × 5 features table (it crashed in the CNN); the answer is the sign of one cell.
    result = train("improved-reinforce", tmp_path / "run", env_id="tests.algos.toy_envs:ToyKinds-v0",
                   env_kwargs={"kind": "float_table"}, total_steps=12_000, learning_rate=1e-3, gamma=0.5,
                   epsilon_start=0.05, epsilon_end=0.0, **FAST)
    assert result["eval"]["episodic_return"] >= 7.5  # of 8 (chance: 4)
    assert _return(visnav.load_agent(tmp_path / "run", trust_env_module=True), "float_table") >= 7.5


def test_sb3_agent_of_a_channels_last_grid_acts_as_trained(tmp_path):
    # SB3 transposes a channels-last uint8 Box before the features extractor flattens it; the rebuilt agent must
    # flatten the same order (built on the env's untransposed space, it scored 3.0 here, below chance).
    result = train("ppo", tmp_path / "run", env_id="tests.algos.toy_envs:ToyKinds-v0",
                   env_kwargs={"kind": "small_grid"}, total_steps=4_096, learning_rate=1e-3, gamma=0.5,
                   n_steps=32, n_epochs=4, **FAST)
    assert result["eval"]["episodic_return"] >= 7.5
    assert _return(visnav.load_agent(tmp_path / "run", trust_env_module=True), "small_grid") >= 7.5


def test_image_keys_option_and_its_errors(tmp_path):
    common = dict(env_id="tests.algos.toy_envs:ToyKinds-v0", total_steps=64, **FAST)
    train("improved-reinforce", tmp_path / "flat", env_kwargs={"kind": "uint8_chw"}, image_keys=[], **common)
    layout = visnav.load_agent(tmp_path / "flat", trust_env_module=True).policy.layout
    assert (layout.image_shape, layout.vector_dim) == (None, 768)
    train("ppo", tmp_path / "forced", env_kwargs={"kind": "float_table"}, image_keys=["obs"], encoder="res_attn_lite",
          n_steps=8, n_epochs=1, **common)
    forced = visnav.load_agent(tmp_path / "forced", trust_env_module=True)
    assert {lay.image_shape for lay in _layouts(forced)} == {(1, 5, 5)}
    with pytest.raises(ConfigError, match="too small for 'paper_cnn', which takes 11×11"):
        train("improved-reinforce", tmp_path / "small", env_kwargs={"kind": "float_table"}, image_keys=["obs"],
              **common)
    with pytest.raises(ConfigError, match="^image_keys: 'camera' is not an observation key"):
        train("dqn", tmp_path / "bad", env_kwargs={"kind": "uint8_hwc"}, image_keys=["camera"], **common)


def test_cli_too_small_image_is_one_line_exit_2(tmp_path):
    proc = cli("train", "--algo", "improved-reinforce", "--env", "tests.algos.toy_envs:ToyKinds-v0", "--steps", "64",
               "--out", str(tmp_path / "run"), "--set", "env_kwargs.kind=float_table", "--set", "image_keys=[obs]")
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "too small for 'paper_cnn'" in proc.stderr
