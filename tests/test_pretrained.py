"""The shipped pretrained policy: present, small, trained by the shipped recipe, usable everywhere."""

from __future__ import annotations

import json
import subprocess
import sys

import gymnasium as gym
import pytest

import visnav
from visnav.config import load_yaml
from visnav.pretrained import pretrained_checkpoint, recipe_path


def test_pretrained_is_shipped_small_and_documented():
    folder = pretrained_checkpoint()
    weights = sorted(folder.glob("step_*.safetensors"))
    assert len(weights) == 1
    assert weights[0].stat().st_size <= 1_000_000  # the claim: ≤ 1 MB of weights after pruning
    card = (folder / "MODEL_CARD.md").read_text()
    assert "recipe.yaml" in card and "NSR" in card


def test_pretrained_was_trained_by_the_shipped_recipe():
    meta = json.loads(sorted(pretrained_checkpoint().glob("step_*.json"))[0].read_text())
    recipe = load_yaml(recipe_path())
    trained = meta["config"]
    for key, value in recipe.items():
        if key != "seed":
            assert trained[key] == value, key
    assert meta["compressed"]["params_after"] < meta["compressed"]["params_before"]


def test_load_agent_pretrained_drives_an_episode():
    agent = visnav.load_agent("pretrained")
    env = gym.make("VisNav-Suite-v0", split="test", **agent.env_kwargs)
    obs, _ = env.reset(seed=0)
    agent.reset()
    for _ in range(30):
        action = agent.act(obs, deterministic=True)
        assert env.action_space.contains(action)
        logits = agent.logits(obs)
        assert logits.shape == (env.action_space.n,) and action == int(logits.argmax())
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert isinstance(agent.value(obs), float)


def test_pretrained_agent_names_what_an_observation_lacks():
    agent = visnav.load_agent("pretrained")
    assert agent.env_kwargs == {"observation_keys": ["rgb", "depth", "state", "route"]}
    fix = (r"gym\.make\(ID, \*\*agent\.env_kwargs\), "
           r"here gym\.make\(ID, observation_keys=\['rgb', 'depth', 'state', 'route'\]\)")
    obs, _ = gym.make("VisNav-Curve-v0").reset(seed=0)  # the default keys: no route (a bare KeyError before)
    with pytest.raises(ValueError, match=r"^observation does not fit the agent \(missing key 'route'\): .*" + fix):
        agent.act(obs)
    small, _ = gym.make("VisNav-Curve-v0", width=32, height=32, **agent.env_kwargs).reset(seed=0)
    with pytest.raises(ValueError, match=r"'rgb' has shape \(3, 32, 32\) instead of \(3, 64, 64\); 'depth' has shape"):
        agent.value(small)
    vec = gym.make_vec("VisNav-Curve-v0", num_envs=2, vectorization_mode="vector_entry_point")
    batch, _ = vec.reset(seed=0)
    with pytest.raises(ValueError, match="missing key 'route'"):
        agent.act_batch(batch)
    vec.close()
    right, _ = gym.make("VisNav-Curve-v0", **agent.env_kwargs).reset(seed=0)
    assert agent.act(right) == int(agent.logits(right).argmax())


@pytest.mark.slow
def test_evaluate_pretrained_cli_prints_nsr():
    proc = subprocess.run([sys.executable, "-m", "visnav.cli", "evaluate", "--pretrained", "--suite", "sim",
                           "--split", "test", "--episodes", "2", "--json"], capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["episodes"] == 2 and 0.0 <= result["nsr"] <= 100.0


@pytest.mark.slow
def test_export_pretrained_cli_writes_values_in_reward_units(tmp_path):
    # The recipe trains the critic on rewards × reward_scale; the exported value must match agent.value
    # (env reward units), not the raw value head.
    from visnav.deploy.ort_policy import OnnxPolicy

    out = tmp_path / "pretrained.onnx"
    # the exact fp32 graph (the int8 default's figures: tests/deploy/test_onnx.py)
    proc = subprocess.run([sys.executable, "-m", "visnav.cli", "export", "--pretrained", "--weights", "fp32",
                           "--out", str(out)], capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    agent = visnav.load_agent("pretrained")
    assert agent.value_scale == pytest.approx(1.0 / agent.meta["config"]["reward_scale"])
    env = gym.make("VisNav-Suite-v0", split="test", **agent.env_kwargs)
    obs, _ = env.reset(seed=1)
    logits, value = OnnxPolicy(out)({k: v.astype("float32") for k, v in obs.items()})
    assert float(value[0]) == pytest.approx(agent.value(obs), rel=1e-3, abs=1e-3)
    assert int(logits.argmax()) == agent.act(obs, deterministic=True)
