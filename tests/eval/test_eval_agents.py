"""``PolicyAgent.value`` in the env's reward units, and what the runner records from it."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

import visnav
from tests.eval.conftest import HANDMADE_ENV, handmade_checkpoint
from visnav.eval.metrics import aggregate_metrics
from visnav.eval.runner import evaluate

SCALE = 0.01


@pytest.fixture(scope="module")
def agents(tmp_path_factory):
    base = tmp_path_factory.mktemp("handmade")
    return {"raw": visnav.load_agent(handmade_checkpoint(base / "raw", reward_scale=1.0, seed=2)),
            "scaled": visnav.load_agent(handmade_checkpoint(base / "scaled", reward_scale=SCALE, seed=4)),
            "reinforce": visnav.load_agent(handmade_checkpoint(base / "reinforce", algo="reinforce"))}


@pytest.fixture(scope="module")
def obs(agents):
    env = gym.make(HANDMADE_ENV, **agents["raw"].env_kwargs)
    first, _ = env.reset(seed=0)
    env.close()
    return first


def critic_head(agent, obs) -> float:
    with torch.no_grad():
        return float(agent.policy(agent._batch(obs))[1][0])


def test_value_undoes_the_reward_scale(agents, obs):
    head = critic_head(agents["scaled"], obs)
    assert abs(head) > 0.1
    assert critic_head(agents["raw"], obs) == pytest.approx(head)  # same weights
    assert agents["raw"].value(obs) == pytest.approx(head)
    assert agents["scaled"].value(obs) == pytest.approx(head / SCALE)


def test_reinforce_has_no_critic(agents, obs):
    assert math.isnan(agents["reinforce"].value(obs))


def test_runner_records_values_in_reward_units_and_the_training_seed(agents):
    kwargs = dict(episodes=1, max_steps=8, progress=False)
    raw = evaluate(lambda env: agents["raw"], "sim", "test", env_kwargs=agents["raw"].env_kwargs, **kwargs)
    scaled = evaluate(lambda env: agents["scaled"], "sim", "test", env_kwargs=agents["scaled"].env_kwargs, **kwargs)
    (r,), (s,) = raw, scaled
    assert np.array_equal(r.action, s.action)  # same weights, same episode
    np.testing.assert_allclose(s.value, r.value / SCALE, rtol=1e-5)
    assert (r.seed, s.seed) == (2, 4)
    none = evaluate(lambda env: agents["reinforce"], "sim", "test", env_kwargs=agents["reinforce"].env_kwargs,
                    **kwargs)
    assert np.all(np.isnan(none[0].value))
    assert math.isnan(aggregate_metrics(none)["value_rmse"])


def test_value_after_act_reuses_the_forward_pass_of_that_observation_only(agents, obs):
    agent = agents["scaled"]
    env = gym.make(HANDMADE_ENV, **agent.env_kwargs)
    other, _ = env.reset(seed=7)
    env.close()
    assert critic_head(agent, other) != pytest.approx(critic_head(agent, obs))
    agent.act(obs)
    calls = []
    hook = agent.policy.register_forward_hook(lambda *a: calls.append(1))
    try:
        assert agent.value(obs) == pytest.approx(critic_head(agent, obs) / SCALE, rel=1e-6)
        assert calls == [1]  # only critic_head's own pass: value() reused act()'s
        # another observation object is evaluated afresh, never answered from the cache
        assert agent.value(other) == pytest.approx(critic_head(agent, other) / SCALE, rel=1e-6)
        assert len(calls) == 3
    finally:
        hook.remove()
