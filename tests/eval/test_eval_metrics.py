"""Metrics on hand-built trajectories with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visnav.eval.metrics import (
    AGGREGATE_KEYS,
    MetricConfig,
    aggregate_by,
    aggregate_metrics,
    confusion_matrix,
    cte_mean_abs,
    cte_rms,
    discounted_returns,
    driving_score,
    episode_metrics,
    fault_events,
    latency_percentiles_ms,
    navigation_stability,
    path_deviation_rate,
    response_events,
    route_completion,
    seed_scores,
    spl,
    steering_reversal_mask,
    suite_confusion_matrix,
    value_errors,
)

PERCENT_KEYS = (
    "nsr",
    "collision_rate",
    "timeout_rate",
    "path_deviation_rate",
    "stability",
    "accuracy",
    "macro_recall",
    "spl",
    "route_completion",
    "driving_score",
)


def failed(make_trace, kind=None, **overrides):
    """An episode that did not reach the goal: a collision of ``kind`` or a timeout."""
    if kind is None:
        return make_trace(success=False, timeout=True, **overrides)
    return make_trace(success=False, collision=True, collision_kind=kind, **overrides)


# ----------------------------------------------------------------- outcome metrics


def test_nsr_counts_only_clean_successes(make_trace):
    traces = [make_trace(), failed(make_trace, "static"), failed(make_trace), make_trace()]
    result = aggregate_metrics(traces)
    assert result["episodes"] == 4
    assert result["nsr"] == pytest.approx(50.0)
    assert result["collision_rate"] == pytest.approx(25.0)
    assert result["timeout_rate"] == pytest.approx(25.0)


def test_spl(make_trace):
    assert spl(make_trace(shortest_path_length=30.0, path_length_driven=40.0)) == pytest.approx(75.0)
    assert spl(make_trace(shortest_path_length=30.0, path_length_driven=25.0)) == pytest.approx(100.0)
    assert spl(failed(make_trace, shortest_path_length=30.0, path_length_driven=30.0)) == 0.0
    traces = [make_trace(shortest_path_length=30.0, path_length_driven=40.0), failed(make_trace)]
    assert aggregate_metrics(traces)["spl"] == pytest.approx(37.5)


def test_route_completion_uses_furthest_progress(make_trace):
    progress = np.array([0.0, 10.0, 30.0, 25.0])
    assert route_completion(failed(make_trace, route_progress=progress, action=[0] * 4)) == pytest.approx(
        75.0
    )
    assert route_completion(failed(make_trace, route_progress=progress * 2, action=[0] * 4)) == 100.0
    # On success the route is complete even if the last progress sample is short of the goal.
    assert route_completion(make_trace(route_progress=progress, action=[0] * 4)) == 100.0
    assert route_completion(failed(make_trace, n_steps=0)) == 0.0


@pytest.mark.parametrize(
    ("kind", "penalty"), [("pedestrian", 0.5), ("vehicle", 0.6), ("static", 0.65), ("kerb", 0.65)]
)
def test_driving_score_applies_collision_penalty(make_trace, kind, penalty):
    progress = np.array([0.0, 10.0, 20.0, 20.0])
    trace = failed(make_trace, kind, route_progress=progress, action=[0] * 4)
    assert driving_score(trace) == pytest.approx(50.0 * penalty)


def test_driving_score_aggregate_and_custom_penalties(make_trace):
    progress = np.array([0.0, 20.0])
    traces = [
        make_trace(),
        failed(make_trace, "pedestrian", route_progress=progress, action=[0, 0]),
        failed(make_trace, route_progress=progress, action=[0, 0]),
    ]
    # (100 + 50·0.5 + 50·1) / 3: a timeout is penalised only through route completion.
    assert aggregate_metrics(traces)["driving_score"] == pytest.approx(175.0 / 3)
    strict = MetricConfig(
        infraction_penalties={"pedestrian": 0.0, "vehicle": 0.0, "static": 0.0, "kerb": 0.0}
    )
    assert aggregate_metrics(traces, strict)["driving_score"] == pytest.approx(150.0 / 3)


def test_collisions_per_km(make_trace):
    traces = [
        failed(make_trace, "vehicle", path_length_driven=100.0),
        failed(make_trace, "kerb", path_length_driven=150.0),
        make_trace(path_length_driven=250.0),
    ]
    result = aggregate_metrics(traces)
    assert result["distance_km"] == pytest.approx(0.5)
    assert result["collisions_per_km"] == pytest.approx(4.0)
    assert math.isnan(aggregate_metrics([make_trace(path_length_driven=0.0)])["collisions_per_km"])


# ----------------------------------------------------------------- path following and stability


def test_path_deviation_rate_and_cte_statistics(make_trace):
    cte = np.array([0.0, 0.6, -0.7, 0.5, 0.2])
    assert path_deviation_rate(cte) == pytest.approx(40.0)  # 0.5 itself is not a deviation
    assert cte_mean_abs(cte) == pytest.approx(0.4)
    assert cte_rms(cte) == pytest.approx(math.sqrt(1.14 / 5))
    # Pooled over steps, not averaged over episodes: 2 deviating of 5 + 0 of 15 steps = 10 %.
    traces = [make_trace(cte=cte), make_trace(cte=np.zeros(15))]
    assert aggregate_metrics(traces)["path_deviation_rate"] == pytest.approx(10.0)
    assert math.isnan(path_deviation_rate(np.empty(0)))


STABILITY_ACTIONS = np.array([1, 2, 0, 1, 0, 0, 0, 2, 5, 3, 4])


@pytest.mark.parametrize(
    ("gap", "reversal_steps", "stability"),
    [(0, [1, 10], 80.0), (1, [1, 3, 9, 10], 60.0), (2, [1, 3, 9, 10], 60.0), (3, [1, 3, 7, 9, 10], 50.0)],
)
def test_stability_with_neutral_gaps(gap, reversal_steps, stability):
    mask = steering_reversal_mask(STABILITY_ACTIONS, max_neutral_gap=gap)
    assert np.flatnonzero(mask).tolist() == reversal_steps
    assert navigation_stability(STABILITY_ACTIONS, max_neutral_gap=gap) == pytest.approx(stability)


def test_stability_ignores_same_side_changes_and_brakes():
    # 15° ↔ 30° on the same side, brakes and straights are never reversals.
    assert navigation_stability([1, 3, 1, 5, 3, 0, 1, 5, 5]) == 100.0
    assert navigation_stability([2, 4, 4, 2, 0, 5]) == 100.0
    assert math.isnan(navigation_stability([3]))


def test_stability_aggregate_pools_transitions(make_trace):
    traces = [make_trace(action=STABILITY_ACTIONS), make_trace(action=np.zeros(11, dtype=int))]
    result = aggregate_metrics(traces)
    assert result["steering_reversals"] == 4
    assert result["stability"] == pytest.approx(100.0 * (20 - 4) / 20)


# ----------------------------------------------------------------- timing


def test_decision_time_percentiles_in_ms(make_trace):
    latency = np.arange(1, 101) / 1000.0
    median, p95 = latency_percentiles_ms(latency)
    assert median == pytest.approx(50.5)
    assert p95 == pytest.approx(95.05)
    with_nan = np.concatenate([latency, [np.nan] * 10])
    assert latency_percentiles_ms(with_nan) == pytest.approx((50.5, 95.05))
    assert all(math.isnan(v) for v in latency_percentiles_ms(np.full(3, np.nan)))
    result = aggregate_metrics([make_trace(decision_latency_s=latency, action=np.zeros(100, dtype=int))])
    assert result["decision_time_median_ms"] == pytest.approx(50.5)
    assert math.isnan(result["planning_time_median_ms"])


def test_response_time_to_steering_and_unanswered_events(make_trace):
    flags = [False, False, True, True, True, True, False, True, True]
    actions = [0, 0, 0, 0, 1, 1, 0, 0, 0]
    trace = make_trace(action=actions, obstacle_in_corridor=flags)
    events = response_events(trace.time, trace.action, trace.speed, trace.obstacle_in_corridor)
    assert [(e.onset_step, e.response_step) for e in events] == [(2, 4), (7, None)]
    assert events[0].response_time_s == pytest.approx(0.2)
    result = aggregate_metrics([trace])
    assert result["response_time_s"] == pytest.approx(0.2)
    assert result["response_events"] == 2 and result["response_events_unanswered"] == 1


def test_response_by_speed_drop_brake_and_at_onset(make_trace):
    slowing = make_trace(
        action=[1] * 5, speed=[2.0, 2.0, 2.0, 1.95, 1.85], obstacle_in_corridor=[False] + [True] * 4
    )
    # Already turning before onset (action unchanged): the 0.1 m/s speed drop counts, at step 4.
    assert aggregate_metrics([slowing])["response_time_s"] == pytest.approx(0.3)
    braking = make_trace(action=[0, 0, 5, 5], obstacle_in_corridor=[False, True, True, True])
    assert aggregate_metrics([braking])["response_time_s"] == pytest.approx(0.1)
    immediate = make_trace(action=[3, 3], obstacle_in_corridor=[True, True])
    assert aggregate_metrics([immediate])["response_time_s"] == pytest.approx(0.0)
    # A change to straight is not evasive.
    straightening = make_trace(action=[1, 0, 0], obstacle_in_corridor=[False, True, True])
    assert math.isnan(aggregate_metrics([straightening])["response_time_s"])
    assert math.isnan(aggregate_metrics([make_trace()])["response_time_s"])


def test_fault_recovery_time(make_trace):
    cte = [0.0, 0.6, 0.4, 0.3, 0.1, 0.0, 0.0, 0.7, 0.7]
    clearance = [5.0, 5.0, 5.0, 5.0, 5.0, 0.8, 1.2, 5.0, 5.0]
    trace = make_trace(cte=cte, clearance=clearance)
    events = fault_events(trace.time, trace.cte, trace.clearance)
    assert [(e.start_step, e.recovered_step) for e in events] == [(1, 4), (5, 6), (7, None)]
    assert events[0].recovery_time_s == pytest.approx(0.3)
    assert events[1].recovery_time_s == pytest.approx(0.1)
    result = aggregate_metrics([trace])
    assert result["fault_recovery_time_s"] == pytest.approx(0.2)  # censored fault excluded
    assert result["faults"] == 3 and result["faults_unrecovered"] == 1


def test_fault_recovery_needs_both_conditions_and_nan_clearance_is_clear(make_trace):
    # |CTE| back to 0.1 while clearance is still 0.9 (< 1 m): not recovered until clearance returns.
    trace = make_trace(cte=[0.6, 0.1, 0.1, 0.1], clearance=[5.0, 0.9, 0.9, np.nan])
    events = fault_events(trace.time, trace.cte, trace.clearance)
    assert [(e.start_step, e.recovered_step) for e in events] == [(0, 3)]
    assert events[0].recovery_time_s == pytest.approx(0.3)


# ----------------------------------------------------------------- decisions and value


def test_accuracy_macro_recall_and_confusion(make_trace):
    expert = [0, 0, 1, 2, 3, 5, -1]
    actions = [0, 1, 1, 2, 4, 5, 3]
    matrix = confusion_matrix(np.array(expert), np.array(actions))
    expected = np.zeros((6, 6), dtype=int)
    for i, j in [(0, 0), (0, 1), (1, 1), (2, 2), (3, 4), (5, 5)]:
        expected[i, j] += 1
    np.testing.assert_array_equal(matrix, expected)
    result = aggregate_metrics([make_trace(action=actions, expert_action=expert)])
    assert result["accuracy"] == pytest.approx(400 / 6)
    # Recall per present expert class: 0 → 1/2, 1 → 1, 2 → 1, 3 → 0, 5 → 1; class 4 absent.
    assert result["macro_recall"] == pytest.approx(70.0)
    assert result["labelled_steps"] == 6
    unlabelled = aggregate_metrics([make_trace()])
    assert math.isnan(unlabelled["accuracy"]) and math.isnan(unlabelled["macro_recall"])


def test_suite_confusion_matrix_pools_episodes(make_trace):
    traces = [
        make_trace(action=[0, 1], expert_action=[0, 2]),
        make_trace(action=[4, 4], expert_action=[4, -1]),
    ]
    matrix = suite_confusion_matrix(traces)
    assert matrix.sum() == 3 and matrix[0, 0] == 1 and matrix[2, 1] == 1 and matrix[4, 4] == 1


def test_discounted_returns_and_value_errors(make_trace):
    np.testing.assert_allclose(discounted_returns(np.array([1.0, 1.0, 1.0]), gamma=0.5), [1.75, 1.5, 1.0])
    errors = value_errors(np.array([2.0, 1.5, 0.5]), np.array([1.75, 1.5, 1.0]))
    assert errors.rmse_raw == pytest.approx(math.sqrt(0.3125 / 3))
    assert errors.mae_raw == pytest.approx(0.25)
    assert errors.return_range == pytest.approx(0.75)
    assert errors.rmse == pytest.approx(math.sqrt(0.3125 / 3) / 0.75)
    assert errors.mae == pytest.approx(1 / 3)
    trace = make_trace(reward=[1.0, 1.0, 1.0], value=[2.0, 1.5, 0.5])
    result = aggregate_metrics([trace], MetricConfig(gamma=0.5))
    assert result["value_rmse"] == pytest.approx(errors.rmse)
    assert result["value_mae"] == pytest.approx(errors.mae)


def test_value_errors_default_gamma_and_missing_values(make_trace):
    rewards = np.array([0.0, 0.0, 100.0])
    expected = [0.99**2 * 100, 0.99 * 100, 100.0]
    np.testing.assert_allclose(discounted_returns(rewards), expected)
    # Perfect critic except on one unknown (NaN) step.
    trace = make_trace(reward=rewards, value=[expected[0], np.nan, expected[2]])
    result = aggregate_metrics([trace])
    assert result["value_rmse"] == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(aggregate_metrics([make_trace()])["value_rmse"])


# ----------------------------------------------------------------- aggregation plumbing


def test_aggregate_keys_and_empty_input(make_trace):
    result = episode_metrics(make_trace())
    assert tuple(result) == AGGREGATE_KEYS
    assert all(isinstance(v, float) for v in result.values())
    empty = aggregate_metrics([])
    assert empty["episodes"] == 0
    assert all(math.isnan(empty[k]) for k in PERCENT_KEYS)


def test_aggregate_by_and_seed_scores(make_trace):
    traces = []
    for algo, successes in (("improved-reinforce", (1, 1, 1)), ("ppo", (1, 0, 0))):
        for seed in range(3):
            for suite in ("sim", "urban"):
                ok = successes[seed] == 1 or suite == "sim"
                traces.append(
                    make_trace(algo=algo, seed=seed, suite=suite)
                    if ok
                    else failed(make_trace, algo=algo, seed=seed, suite=suite)
                )
    rows = aggregate_by(traces, keys=("algo", "suite"))
    by_key = {(r["algo"], r["suite"]): r for r in rows}
    assert by_key[("ppo", "urban")]["nsr"] == pytest.approx(100 / 3)
    assert by_key[("ppo", "sim")]["nsr"] == 100.0
    scores = seed_scores(traces, "nsr", group_key="algo", task_key="suite")
    assert list(scores) == ["improved-reinforce", "ppo"]
    np.testing.assert_array_equal(scores["ppo"], [[100, 100], [100, 0], [100, 0]])
    np.testing.assert_array_equal(seed_scores(traces, "nsr", task_key=None)["ppo"], [[100], [50], [50]])
    with pytest.raises(KeyError):
        seed_scores(traces, "not_a_metric")
    with pytest.raises(ValueError, match="seed=2"):
        seed_scores(traces[:-1], "nsr")


# ----------------------------------------------------------------- properties


actions_strategy = st.lists(st.integers(0, 5), min_size=0, max_size=60)


@settings(max_examples=60, deadline=None)
@given(actions=actions_strategy, data=st.data())
def test_percent_metrics_are_bounded(make_trace, actions, data):
    n = len(actions)
    cte = data.draw(st.lists(st.floats(-3, 3), min_size=n, max_size=n))
    expert = data.draw(st.lists(st.integers(-1, 5), min_size=n, max_size=n))
    kind = data.draw(st.sampled_from([None, "pedestrian", "vehicle", "static", "kerb", "timeout"]))
    outcome = (
        {}
        if kind is None
        else {"success": False, "timeout": True}
        if kind == "timeout"
        else {"success": False, "collision": True, "collision_kind": kind}
    )
    trace = make_trace(action=actions, cte=cte, expert_action=expert, **outcome)
    result = aggregate_metrics([trace])
    for key in PERCENT_KEYS:
        assert math.isnan(result[key]) or 0.0 <= result[key] <= 100.0, key
    assert result["driving_score"] <= result["route_completion"]


@settings(max_examples=60, deadline=None)
@given(actions=actions_strategy)
def test_stability_decreases_as_more_neutral_gaps_are_bridged(actions):
    values = [navigation_stability(actions, max_neutral_gap=g) for g in range(5)]
    if len(actions) < 2:
        assert all(math.isnan(v) for v in values)
    else:
        assert all(a >= b for a, b in zip(values, values[1:], strict=False))
        mirrored = [{1: 2, 2: 1, 3: 4, 4: 3}.get(a, a) for a in actions]
        assert navigation_stability(mirrored) == navigation_stability(actions)


@settings(max_examples=60, deadline=None)
@given(actions=st.lists(st.integers(0, 5), min_size=1, max_size=60))
def test_policy_equal_to_expert_is_perfect(make_trace, actions):
    result = aggregate_metrics([make_trace(action=actions, expert_action=actions)])
    assert result["accuracy"] == 100.0 and result["macro_recall"] == 100.0
    assert suite_confusion_matrix([make_trace(action=actions, expert_action=actions)]).sum() == len(actions)


def test_episode_rows(make_trace):
    from visnav.eval.metrics import EPISODE_ID_KEYS, episode_rows

    rows = episode_rows([make_trace(seed=3, scenario_id="curve-7"), failed(make_trace, "vehicle")])
    assert tuple(rows[0])[: len(EPISODE_ID_KEYS)] == EPISODE_ID_KEYS
    assert rows[0]["seed"] == 3 and rows[0]["scenario_id"] == "curve-7" and rows[0]["nsr"] == 100.0
    assert rows[1]["nsr"] == 0.0 and rows[1]["collisions_per_km"] == pytest.approx(25.0)
