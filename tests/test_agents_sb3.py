"""``visnav.load_agent`` on Stable-Baselines3 checkpoints (ppo, dqn, sac, ddpg, transformer-ppo)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

import visnav
from visnav.agents import SB3Agent, nearest_discrete_action
from visnav.algos.checkpoint import CheckpointError, load_checkpoint, module_state
from visnav.cli import main
from visnav.eval.records import read_jsonl
from visnav.train import train

COMMON = dict(env_id="VisNav-Straight-v0", env_kwargs={"width": 32, "height": 32}, total_steps=128, num_envs=2,
              eval_every=0, eval_episodes=1, progress=False, log_every=64)
OFF_POLICY = dict(buffer_size=500, learning_starts=32)
EXTRA = {"ppo": dict(n_steps=32, n_epochs=1), "dqn": OFF_POLICY, "sac": OFF_POLICY, "ddpg": OFF_POLICY}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("sb3")
    return {algo: train(algo, base / algo, **COMMON, **extra) and base / algo for algo, extra in EXTRA.items()}


@pytest.mark.parametrize("algo", list(EXTRA))
def test_load_agent_rebuilds_the_trained_policy(runs, algo):
    agent = visnav.load_agent(runs[algo])
    assert isinstance(agent, SB3Agent) and agent.meta["algo"] == algo
    tensors, _ = load_checkpoint(runs[algo])
    saved = module_state("policy", tensors)
    state = agent.policy.state_dict()
    assert saved.keys() == state.keys()
    assert all(torch.equal(saved[k], state[k]) for k in saved)
    env = gym.make("VisNav-Straight-v0", **agent.env_kwargs)
    obs, _ = env.reset(seed=1)
    agent.reset()
    action = agent.act(obs, deterministic=True)
    assert np.array_equal(np.asarray(action), np.asarray(agent.act(obs, deterministic=True)))  # greedy: repeatable
    if algo in ("sac", "ddpg"):
        assert agent.continuous and env.action_space.contains(action)
        assert 0 <= agent.discrete_action(action) <= 5
    else:
        assert not agent.continuous and isinstance(action, int) and 0 <= action <= 5
    assert np.isfinite(agent.value(obs))
    for _ in range(5):  # the env takes what act returns
        obs, *_ = env.step(agent.act(obs))
    env.close()


def test_ppo_value_is_the_critic(runs):
    agent = visnav.load_agent(runs["ppo"])
    env = gym.make("VisNav-Straight-v0", **agent.env_kwargs)
    obs, _ = env.reset(seed=0)
    with torch.no_grad():
        tensor, _ = agent.policy.obs_to_tensor(obs)
        expected = float(agent.policy.predict_values(tensor)[0, 0])
    assert agent.value(obs) == pytest.approx(expected)
    env.close()


def test_sac_value_is_the_critic_at_the_actors_mean(runs):
    agent = visnav.load_agent(runs["sac"])
    obs, _ = gym.make("VisNav-Straight-v0", **agent.env_kwargs).reset(seed=0)
    values = []
    for seed in (1, 2):  # the value must not depend on the global RNG (a sampled action would)
        torch.manual_seed(seed)
        values.append(agent.value(obs))
    with torch.no_grad():
        tensor, _ = agent.policy.obs_to_tensor(obs)
        mean = agent.policy.actor(tensor, deterministic=True)
        expected = float(torch.cat(agent.policy.critic(tensor, mean), dim=1).min())
    assert values == [pytest.approx(expected, abs=1e-6)] * 2


def test_evaluate_cli_takes_an_sb3_checkpoint(runs, capsys):
    capsys.readouterr()
    assert main(["evaluate", "--checkpoint", str(runs["dqn"]), "--suite", "sim", "--split", "test",
                 "--episodes", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["algo"] == "dqn" and out["episodes"] == 1 and out["value_rmse"] is not None


@pytest.mark.parametrize("algo", ["sac", "ddpg"])
def test_evaluate_cli_takes_a_continuous_checkpoint(runs, algo, capsys, tmp_path):
    records = tmp_path / "ep.jsonl"
    capsys.readouterr()
    assert main(["evaluate", "--checkpoint", str(runs[algo]), "--suite", "sim", "--split", "test",
                 "--episodes", "1", "--records", str(records), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["algo"] == algo and out["episodes"] == 1 and out["stability"] is not None
    (trace,) = read_jsonl(records)
    assert trace.n_steps > 0 and 0 <= trace.action.min() and trace.action.max() <= 5
    assert trace.seed == json.loads(next((runs[algo] / "checkpoints").glob("*.json")).read_text())["config"]["seed"]


def test_sb3_agent_names_a_wrong_observation(runs):
    agent = visnav.load_agent(runs["dqn"])
    obs, _ = gym.make("VisNav-Straight-v0").reset(seed=0)  # 64x64: the run trained at 32x32
    fix = r"gym\.make\(ID, \*\*agent\.env_kwargs\), here gym\.make\(ID, width=32, height=32\)"
    with pytest.raises(ValueError, match=r"'rgb' has shape \(3, 64, 64\) instead of \(3, 32, 32\).*" + fix):
        agent.act(obs)
    with pytest.raises(ValueError, match=r"missing key 'state'"):
        agent.value({k: v for k, v in gym.make("VisNav-Straight-v0", **agent.env_kwargs).reset(seed=0)[0].items()
                     if k != "state"})


def test_corrupt_sb3_checkpoint_is_a_checkpoint_error(runs, tmp_path):
    folder = tmp_path / "checkpoints"
    folder.mkdir()
    for f in (runs["ppo"] / "checkpoints").iterdir():
        data = f.read_bytes()
        (folder / f.name).write_bytes(data[: len(data) // 2] if f.suffix == ".safetensors" else data)
    with pytest.raises(CheckpointError):
        visnav.load_agent(tmp_path)


def test_nearest_discrete_action():
    assert nearest_discrete_action(np.array([0.0, 0.0])) == 0  # straight at 2 m/s
    assert nearest_discrete_action(np.array([0.5, 0.0])) == 1  # 15° left
    assert nearest_discrete_action(np.array([-0.5, 0.0])) == 2
    assert nearest_discrete_action(np.array([1.0, 0.0])) == 3
    assert nearest_discrete_action(np.array([-0.9, 0.0])) == 4
    assert nearest_discrete_action(np.array([0.3, -1.0])) == 5  # standing still: brake
