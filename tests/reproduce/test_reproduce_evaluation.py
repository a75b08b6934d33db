"""The reproduction's evaluation building blocks run through the one loop (:func:`visnav.eval.runner.evaluate`)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from tests.eval.conftest import HANDMADE_ENV, handmade_checkpoint
from visnav.agents import PolicyAgent, nearest_discrete_action
from visnav.eval.metrics import aggregate_metrics
from visnav.eval.records import read_jsonl
from visnav.planner import BatchPlannerAgent
from visnav.reproduce import stages as S
from visnav.reproduce.gif import record_episode


class Veer:
    """A continuous-control agent: a slight left, slowly."""

    continuous = True

    def reset(self) -> None:
        pass

    def act(self, obs, deterministic=True):
        return np.array([0.3, -0.2], dtype=np.float32)

    def discrete_action(self, command):
        return nearest_discrete_action(command)


def test_agent_factory_value_is_scaled_once(tmp_path):
    factory, kwargs = S.agent_factory(handmade_checkpoint(tmp_path / "run", reward_scale=0.01, seed=3))
    agent = factory(None)
    assert isinstance(agent, PolicyAgent)
    assert dict(kwargs) == {"width": 32, "height": 32}
    env = gym.make(HANDMADE_ENV, **kwargs)
    obs, _ = env.reset(seed=0)
    env.close()
    with torch.no_grad():
        head = float(agent.policy(agent._batch(obs))[1][0])
    assert agent.value(obs) == pytest.approx(head / 0.01)


def test_evaluate_to_jsonl_continuous_capped_and_resumed(tmp_path):
    path = tmp_path / "records" / "veer__s5.jsonl"
    kwargs = dict(episodes=2, algo="veer", train_seed=5, seed=0, max_steps=12,
                  env_kwargs={"width": 32, "height": 32, "action_mode": "continuous"})
    traces = S.evaluate_to_jsonl(path, lambda env: Veer(), "sim/straight", **kwargs)
    assert len(traces) == 2 and path.exists()
    assert all(t.n_steps == 12 and t.timeout for t in traces)  # the cap
    assert all(t.seed == 5 for t in traces) and [t.extra["env_seed"] for t in traces] == [0, 1]
    assert all(set(t.action.tolist()) == {nearest_discrete_action(np.array([0.3, -0.2]))} for t in traces)
    assert not list(path.parent.glob(".*.tmp"))

    def fail(env):
        raise AssertionError("an existing records file is read, not re-evaluated")

    again = S.evaluate_to_jsonl(path, fail, "sim/straight", **kwargs)
    assert [t.to_json() for t in again] == [t.to_json() for t in read_jsonl(path)]
    assert [t.n_steps for t in again] == [t.n_steps for t in traces]


def test_planner_factory_reports_planning_time(tmp_path):
    env_kwargs = {"width": 32, "height": 32}
    assert isinstance(S.planner_factory(gym.make_vec(HANDMADE_ENV, num_envs=2, vectorization_mode="vector_entry_point",
                                                    **env_kwargs)), BatchPlannerAgent)
    traces = S.evaluate_suite(S.planner_factory, "planner", 0, "sim", tmp_path, 1, env_kwargs=env_kwargs, max_steps=10)
    assert len(traces) == 3 and all(t.seed == 0 for t in traces)
    assert all(np.all(np.isfinite(t.planning_latency_s)) for t in traces)
    assert math.isfinite(aggregate_metrics(traces)["planning_time_median_ms"])
    assert sorted(p.parent.name for p in (tmp_path / "records" / "sim").glob("*/planner__s0.jsonl")) == \
        ["curve", "dense", "straight"]


def test_gif_episode_runs_through_the_runner():
    frames, trace = record_episode(lambda env: Veer(), "sim", "test", 0,
                                   {"width": 32, "height": 32, "action_mode": "continuous"}, max_steps=6)
    assert len(frames) == trace.n_steps == 6  # the scene before each decision
    assert frames[0].ndim == 3 and frames[0].dtype == np.uint8
