"""A policy's decision rule end to end: the agent, the runner, ``visnav evaluate`` and the training-time evaluation."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

import visnav
from tests.eval.conftest import HANDMADE_ENV, handmade_checkpoint
from visnav.cli import main
from visnav.envs.decision import SCORE_TEMPERATURE, DecisionRule
from visnav.eval.runner import evaluate


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    base = tmp_path_factory.mktemp("decision")
    return {"argmax": handmade_checkpoint(base / "argmax"),
            "interp": handmade_checkpoint(base / "interp", decision_rule="interpolation",
                                          interpolation_smoothing=0.5)}


def probabilities(agent, obs) -> np.ndarray:
    with torch.no_grad():
        return torch.softmax(agent.policy(agent._batch(obs))[0], 1)[0].double().numpy()


def test_the_run_config_picks_the_rule_and_the_env_mode(folders):
    plain, interp = visnav.load_agent(folders["argmax"]), visnav.load_agent(folders["interp"])
    assert not plain.continuous and "action" not in plain.env_kwargs
    assert interp.continuous and interp.decision == DecisionRule("interpolation", 0.5)
    assert interp.env_kwargs["action"]["mode"] == "interpolation"
    assert interp.env_kwargs["action"]["interpolation_smoothing"] == 0.5
    env = gym.make(HANDMADE_ENV, **interp.env_kwargs)
    obs, _ = env.reset(seed=0)
    command = interp.act(obs)
    env.step(command)
    env.close()
    p = probabilities(interp, obs)
    assert command.shape == (6,) and command.dtype == np.float32
    np.testing.assert_allclose(np.exp(SCORE_TEMPERATURE * command.astype(np.float64)), p, rtol=1e-4)
    assert interp.discrete_action(command) == int(p.argmax()) == plain.act(obs)  # same weights
    with pytest.raises(ValueError, match="deterministic"):
        interp.act(obs, deterministic=False)


def test_an_override_replaces_the_rule_of_the_run(folders):
    agent = visnav.load_agent(folders["interp"], DecisionRule())
    assert not agent.continuous and "action" not in agent.env_kwargs
    agent = visnav.load_agent(folders["argmax"], DecisionRule("interpolation"))
    assert agent.continuous and agent.env_kwargs["action"]["interpolation_smoothing"] == 0.0


def test_runner_drives_the_interpolated_command_and_records_the_likeliest_action(folders):
    plain, interp = visnav.load_agent(folders["argmax"]), visnav.load_agent(folders["interp"])
    kwargs = dict(episodes=1, max_steps=12, progress=False)
    (a,) = evaluate(lambda env: plain, "sim", "test", env_kwargs=plain.env_kwargs, **kwargs)
    (b,) = evaluate(lambda env: interp, "sim", "test", env_kwargs=interp.env_kwargs, **kwargs)
    assert a.action[0] == b.action[0]  # same first observation, same likeliest action
    assert set(np.unique(b.action)) <= set(range(6))
    # the blended command is not one of the discrete ones: the two drives part after the first step
    assert not np.allclose(a.x, b.x) or not np.allclose(a.yaw, b.yaw)


def test_evaluate_cli_decision_flags(folders, capsys):
    assert main(["evaluate", "--checkpoint", str(folders["argmax"]), "--suite", "sim", "--episodes", "1",
                 "--decision", "interpolation", "--smoothing", "0.5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 1
    for bad, word in ((["--smoothing", "0.5"], "--smoothing"),
                      (["--decision", "interpolation", "--smoothing", "1.5"], "smoothing")):
        assert main(["evaluate", "--checkpoint", str(folders["argmax"]), "--suite", "sim", "--episodes", "1",
                     *bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and word in err[0]


def test_training_evaluates_with_the_configured_rule(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--algo", "improved-reinforce", "--env", "VisNav-Straight-v0", "--steps", "160",
                 "--out", str(out), "--set", "env_kwargs.width=32", "--set", "env_kwargs.height=32",
                 "--set", "decision_rule=interpolation", "--set", "interpolation_smoothing=0.3",
                 "--set", "eval_episodes=2", "--no-progress", "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert 0.0 <= result["eval"]["success_rate"] <= 100.0
    assert visnav.load_agent(out).decision == DecisionRule("interpolation", 0.3)
    bad = ["train", "--algo", "improved-reinforce", "--steps", "160", "--no-progress"]
    assert main([*bad, "--env", "CartPole-v1", "--out", str(tmp_path / "cp"), "--set",
                 "decision_rule=interpolation"]) == 2
    assert "VisNav env" in capsys.readouterr().err
    assert main([*bad, "--out", str(tmp_path / "x"), "--set", "decision_rule=mean"]) == 2
    assert "decision_rule" in capsys.readouterr().err
