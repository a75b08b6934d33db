"""The evaluation runner on real suite instances with scripted agents and the planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visnav.agents import nearest_discrete_action
from visnav.eval.metrics import aggregate_metrics
from visnav.eval.records import LEFT_15, RIGHT_15, read_jsonl, write_jsonl
from visnav.eval.runner import evaluate, training_seed
from visnav.eval.scripted import lane_keeper_action
from visnav.planner import PlannerAgent
from visnav.sim.suite import get_suite


class LaneKeeper:
    def __init__(self) -> None:
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def act(self, obs, deterministic=True):
        return lane_keeper_action(obs)

    def value(self, obs):
        return 10.0


@pytest.fixture(scope="module")
def traces():
    return evaluate(lambda env: LaneKeeper(), "robustness", "test", episodes=6, algo="lane_keeper",
                    env_kwargs={"width": 32, "height": 32}, progress=False)


def test_one_trace_per_instance_in_suite_order(traces):
    ids = [si.id for si in get_suite("robustness", "test")[:6]]
    assert [t.scenario_id for t in traces] == ids
    assert all(t.algo == "lane_keeper" and t.split == "test" for t in traces)


def test_records_are_consistent_with_outcomes(traces, tmp_path):
    for t in traces:
        assert t.n_steps > 0
        assert np.all(np.diff(t.time) > 0)
        assert t.success == (t.extra["end"] == "goal")
        assert (t.collision_kind is not None) == t.collision
        if t.success:
            assert t.route_progress[-1] >= t.route_length - 0.35
        assert np.all(t.value == 10.0)
    m = aggregate_metrics(traces)
    assert m["nsr"] == pytest.approx(100.0 * np.mean([t.success for t in traces]))
    path = tmp_path / "ep.jsonl"
    write_jsonl(path, traces)
    again = read_jsonl(path)
    assert aggregate_metrics(again)["nsr"] == m["nsr"]
    assert [t.n_steps for t in again] == [t.n_steps for t in traces]


def test_speed_group_kwargs_reach_the_robot(traces):
    """robustness/speed groups set robot.v_ref: a straight driver's cruise speed follows it."""
    insts = get_suite("robustness", "test")[:6]
    checked = 0
    for si, t in zip(insts, traces, strict=True):
        v_ref = si.env_kwargs["robot"]["v_ref"]
        if t.success:
            assert np.max(t.speed) == pytest.approx(v_ref, rel=0.05)
            checked += 1
    assert checked >= 1


class Slalom:
    """A continuous-control agent: ±18° steering, switching every 10 decisions, at a quarter of top speed."""

    continuous = True

    def __init__(self) -> None:
        self.k = 0
        self.commands: list[np.ndarray] = []

    def reset(self) -> None:
        self.k = 0

    def act(self, obs, deterministic=True):
        self.k += 1
        command = np.array([0.6 if (self.k // 10) % 2 else -0.6, -0.5], dtype=np.float32)
        self.commands.append(command)
        return command

    def discrete_action(self, command):
        return nearest_discrete_action(command)


def test_continuous_agent_steps_the_env_with_its_command():
    agent = Slalom()
    envs = []

    def factory(env):
        envs.append(env)
        return agent

    traces = evaluate(factory, "sim", "test", episodes=1, algo="slalom", max_steps=60,
                      env_kwargs={"width": 32, "height": 32, "action_mode": "continuous"}, progress=False)
    (trace,) = traces
    assert trace.n_steps == len(agent.commands) <= 60
    # the env drove the continuous command, not a discrete action at v_ref: a quarter of the top
    # speed on the outer wheel, the inner one 18/60 slower, so the centre moves at 0.85 of it
    cfg = envs[0].cfg
    commanded = 0.25 * min(cfg.action.max_speed, cfg.robot.v_max) * (1.0 - 0.5 * 18.0 / 60.0)
    assert commanded < 0.5 * cfg.robot.v_ref
    assert np.max(trace.speed) == pytest.approx(commanded, abs=0.02)
    # the record holds the nearest discrete action: +-18 deg -> left/right 15 deg
    assert trace.action.tolist() == [nearest_discrete_action(c) for c in agent.commands]
    assert set(trace.action.tolist()) <= {LEFT_15, RIGHT_15}
    m = aggregate_metrics(traces)
    assert 0.0 <= m["stability"] < 100.0  # steering reversals are counted from the recorded actions


def test_non_scalar_command_without_continuous_flag_is_an_error():
    class Undeclared(Slalom):
        continuous = False

    with pytest.raises(TypeError, match="continuous"):
        evaluate(lambda env: Undeclared(), "sim", "test", episodes=1, max_steps=3,
                 env_kwargs={"width": 32, "height": 32, "action_mode": "continuous"}, progress=False)


class Trained(LaneKeeper):
    meta = {"algo": "improved-reinforce", "config": {"seed": 7}}


def test_trace_seed_is_the_training_seed_and_env_seed_is_in_extra(tmp_path):
    kwargs = dict(episodes=2, seed=5, max_steps=5, env_kwargs={"width": 32, "height": 32}, progress=False)
    from_meta = evaluate(lambda env: Trained(), "sim", "test", **kwargs)
    assert [t.seed for t in from_meta] == [7, 7]
    assert [t.extra["env_seed"] for t in from_meta] == [5, 6]
    explicit = evaluate(lambda env: Trained(), "sim", "test", train_seed=3, **kwargs)
    assert [t.seed for t in explicit] == [3, 3]
    # the env seed alone decides the episode (common random numbers across agents and training seeds)
    assert all(np.array_equal(a.x, b.x) for a, b in zip(from_meta, explicit, strict=True))
    untrained = evaluate(lambda env: LaneKeeper(), "sim", "test", **kwargs)
    assert [t.seed for t in untrained] == [0, 0]
    path = tmp_path / "ep.jsonl"
    write_jsonl(path, from_meta)
    again = read_jsonl(path)
    assert [(t.seed, t.extra["env_seed"]) for t in again] == [(7, 5), (7, 6)]


def test_training_seed_reads_checkpoint_metadata():
    assert training_seed(Trained()) == 7
    assert training_seed(LaneKeeper()) == 0
    assert training_seed(LaneKeeper(), default=-1) == -1


def test_planner_planning_time_is_recorded():
    traces = evaluate(PlannerAgent, "sim", "test", episodes=1, algo="planner", max_steps=30,
                      env_kwargs={"width": 32, "height": 32}, progress=False)
    (trace,) = traces
    assert trace.n_steps <= 30
    if trace.n_steps == 30:
        assert trace.timeout and trace.extra["end"] == "timeout"
    assert np.all(np.isfinite(trace.planning_latency_s)) and np.all(trace.planning_latency_s > 0)
    m = aggregate_metrics(traces)
    assert math.isfinite(m["planning_time_median_ms"]) and m["planning_time_median_ms"] > 0
