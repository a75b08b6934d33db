"""One evaluation loop: training-time evaluation and ``visnav evaluate`` agree per scenario, and a
scenario's outcome does not depend on the batch it runs in."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.eval.conftest import handmade_checkpoint
from visnav.algos.config import CommonConfig
from visnav.algos.envs import eval_env_kwargs, make_vector_env
from visnav.algos.torch_base import decide, load_policy
from visnav.cli import main
from visnav.eval.metrics import aggregate_metrics, fault_events
from visnav.eval.records import read_jsonl
from visnav.eval.runner import (
    EVAL_SEED,
    ActAgent,
    Evaluator,
    TraceLabels,
    evaluate,
    run_batch,
    suite_vector_env,
    training_evaluator,
)
from visnav.eval.scripted import LaneKeeper, lane_keeper_action
from visnav.sim.suite import get_suite

SMALL = {"width": 32, "height": 32}


class BatchedLaneKeeper:
    """The scripted lane keeper acting on a whole batch at once."""

    def reset(self) -> None:
        """Stateless."""

    def act_batch(self, obs, active):
        return np.array([lane_keeper_action({k: v[i] for k, v in obs.items()}) for i in range(len(active))])


def test_eval_seed_is_the_training_time_evaluations():
    assert CommonConfig().eval_seed == EVAL_SEED


def test_training_time_evaluation_and_visnav_evaluate_give_a_checkpoint_the_same_episodes(tmp_path):
    folder = handmade_checkpoint(tmp_path / "run")
    policy, _ = load_policy(folder / "checkpoints")
    cfg = CommonConfig(env_id="VisNav-Suite-v0", env_kwargs=dict(SMALL), eval_episodes=3)
    # what Run.evaluate builds: train.py's evaluator factory on the evaluation env's options
    evaluator = training_evaluator(cfg)(eval_env_kwargs(cfg.env_id, cfg.env_kwargs, cfg.eval_env_kwargs))
    try:
        during_training = evaluator.run(ActAgent(decide(policy)))
        summary = evaluator(decide(policy))
    finally:
        evaluator.close()
    records = tmp_path / "records.jsonl"
    assert main(["evaluate", "--checkpoint", str(folder), "--suite", "sim", "--split", "test", "--episodes", "3",
                 "--records", str(records), "--json"]) == 0
    traces = read_jsonl(records)
    assert [t.scenario_id for t in traces] == [si.id for si in get_suite("sim", "test")[:3]]
    assert [t.extra["env_seed"] for t in traces] == [e.env_seed for e in during_training] == [
        EVAL_SEED, EVAL_SEED + 1, EVAL_SEED + 2]
    assert [t.success for t in traces] == [e.success for e in during_training]
    assert [t.n_steps for t in traces] == [e.length for e in during_training]
    assert [float(t.reward.sum()) for t in traces] == pytest.approx([e.episode_return for e in during_training])
    # the same scale as the records' nsr: percent
    assert summary["success_rate"] == pytest.approx(100 * np.mean([t.success for t in traces]))
    assert summary["success_rate"] == pytest.approx(aggregate_metrics(traces)["nsr"])


@pytest.mark.parametrize("suite", ["sim", "robustness/gaussian_snr20"])
def test_a_scenarios_episode_does_not_depend_on_its_batch(suite):
    """Rain (sim) and sensor noise (the SNR group) come from each instance's own stream: a scenario driven
    alone, in a batch of six, or by a per-observation agent in a batch of one is the same episode."""
    kwargs = dict(episodes=6, env_kwargs=SMALL, progress=False, max_steps=150)
    together = evaluate(lambda env: BatchedLaneKeeper(), suite, "test", **kwargs)
    one_by_one = evaluate(lambda env: LaneKeeper(), suite, "test", **kwargs)
    env = suite_vector_env(suite, "test", 1, {**get_suite(suite, "test")[3].env_kwargs, **SMALL})
    try:
        (alone,) = run_batch(env, BatchedLaneKeeper(), [together[3].extra["env_seed"]], [3], max_steps=150,
                             labels=TraceLabels(suite, "test"))
    finally:
        env.close()
    for a, b in zip(together, one_by_one, strict=True):
        assert a.scenario_id == b.scenario_id and a.success == b.success
        assert np.array_equal(a.x, b.x) and np.array_equal(a.action, b.action)
    assert alone.trace.scenario_id == together[3].scenario_id
    assert np.array_equal(alone.trace.x, together[3].x) and np.array_equal(alone.trace.yaw, together[3].yaw)


def test_a_capped_visnav_episode_is_a_timeout_without_success():
    evaluator = Evaluator("VisNav-Suite-v0", {"split": "test", **SMALL}, 2, max_steps=5)
    try:
        episodes = evaluator.run(BatchedLaneKeeper(), record=True)
    finally:
        evaluator.close()
    assert [e.success for e in episodes] == [False, False] and [e.length for e in episodes] == [5, 5]
    assert all(e.trace.timeout and e.trace.extra["end"] == "timeout" for e in episodes)


def test_generic_gymnasium_envs_give_returns_and_lengths_without_success():
    evaluator = Evaluator("CartPole-v1", {}, 4, seed=0)
    try:
        summary = evaluator(lambda obs: np.zeros(len(obs), dtype=np.int64))
        episodes = evaluator.run(ActAgent(lambda obs: np.zeros(len(obs), dtype=np.int64)))
    finally:
        evaluator.close()
    assert math.isnan(summary["success_rate"])
    assert all(e.success is None and e.trace is None and e.length == e.episode_return for e in episodes)
    assert summary["episodic_length"] == pytest.approx(np.mean([e.length for e in episodes]))
    assert 5 < summary["episodic_length"] < 100  # always pushing left topples the pole within a few dozen steps


def test_the_batched_planner_drives_like_the_per_environment_planner():
    from visnav.planner import BatchPlannerAgent, PlannerAgent

    kwargs = dict(episodes=2, env_kwargs=SMALL, progress=False, max_steps=40)
    batched = evaluate(BatchPlannerAgent, "sim", "test", **kwargs)
    single = evaluate(PlannerAgent, "sim", "test", **kwargs)
    for a, b in zip(batched, single, strict=True):
        assert np.array_equal(a.action, b.action) and np.array_equal(a.x, b.x)
        assert np.all(np.isfinite(a.planning_latency_s)) and np.all(a.planning_latency_s > 0)


def test_a_policy_acts_on_a_batch_as_on_each_of_its_observations(tmp_path):
    from visnav.agents import load_agent

    agent = load_agent(handmade_checkpoint(tmp_path / "run", reward_scale=2.0))
    env = suite_vector_env("sim", "test", 3, SMALL)
    try:
        obs, _ = env.reset(seed=[0, 1, 2], options={"instances": [0, 1, 2]})
    finally:
        env.close()
    rows = [{k: v[i] for k, v in obs.items()} for i in range(3)]
    assert agent.act_batch(obs).tolist() == [agent.act(row) for row in rows]
    np.testing.assert_allclose(agent.value_batch(obs), [agent.value(row) for row in rows], rtol=1e-5)


def test_a_group_gives_each_scenario_the_seed_and_episode_it_has_in_the_whole_suite():
    # reproduce evaluates suite groups (sim/curve), visnav evaluate the whole suite: one figure per scenario
    group = evaluate(lambda env: BatchedLaneKeeper(), "sim/curve", "test", episodes=4, env_kwargs=SMALL,
                     progress=False)
    ids = [si.id for si in get_suite("sim", "test")]
    first = min(ids.index(t.scenario_id) for t in group)  # the suite lists its groups one after the other
    whole = {t.scenario_id: t for t in evaluate(lambda env: BatchedLaneKeeper(), "sim", "test", episodes=first + 4,
                                                  env_kwargs=SMALL, progress=False)}
    assert [t.scenario_id for t in group] == [si.id for si in get_suite("sim/curve", "test")[:4]]
    for t in group:
        ref = whole[t.scenario_id]
        assert t.extra["env_seed"] == ref.extra["env_seed"] == EVAL_SEED + ids.index(t.scenario_id)
        assert (t.success, t.collision, t.n_steps) == (ref.success, ref.collision, ref.n_steps)


def test_training_time_evaluation_of_a_group_uses_the_groups_seeds_in_the_whole_suite():
    evaluator = Evaluator("VisNav-Suite-v0", {"suite": "sim/curve", "split": "test", **SMALL}, 2, max_steps=5)
    try:
        seeds = [e.env_seed for e in evaluator.run(BatchedLaneKeeper())]
    finally:
        evaluator.close()
    group = evaluate(lambda env: BatchedLaneKeeper(), "sim/curve", "test", episodes=2, env_kwargs=SMALL,
                     progress=False, max_steps=5)
    ids = [si.id for si in get_suite("sim", "test")]
    assert seeds == [t.extra["env_seed"] for t in group] == [EVAL_SEED + ids.index(t.scenario_id) for t in group]


def test_a_robot_in_its_lane_on_an_empty_road_is_not_in_a_fault():
    # The fault metric (|CTE| > 0.5 m or clearance < 1 m) is about obstacles: the lane centre is ~0.6 m from
    # the kerb, so a clearance that counted kerbs put every episode in one fault from its first step that
    # never recovered. On the empty straight road, driving straight, nothing is near.
    env = make_vector_env("VisNav-Straight-v0", 1, {"width": 32, "height": 32})
    (episode,) = run_batch(env, ActAgent(lambda obs: np.zeros(len(obs["state"]), dtype=np.int64)), [EVAL_SEED],
                           max_steps=60)
    trace = episode.trace
    clearance = np.nan_to_num(np.asarray(trace.clearance, dtype=np.float64), nan=np.inf)
    assert np.all(clearance >= 1.0)
    assert np.max(np.abs(trace.cte)) < 0.5
    assert fault_events(trace.time, trace.cte, trace.clearance) == []
