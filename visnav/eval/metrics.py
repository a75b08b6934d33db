"""Navigation metrics, computed from recorded :class:`EpisodeTrace` objects.

Each metric has a small function on plain arrays (easy to test on hand-built trajectories),
an entry in :func:`episode_metrics` (one episode) and in :func:`aggregate_metrics` (a list of
episodes, e.g. one suite). Formulas and the decisions behind them are in ``docs/metrics.md``.

Conventions:
    * Rates are percentages in [0, 100]: ``nsr``, ``path_deviation_rate``, ``stability``,
      ``accuracy``, ``macro_recall``, ``spl``, ``route_completion``, ``driving_score``,
      ``collision_rate``, ``timeout_rate``.
    * Times are in seconds of simulated time (``response_time_s``, ``fault_recovery_time_s``)
      or milliseconds of wall-clock time (``decision_time_*_ms``, ``planning_time_*_ms``).
    * A metric that cannot be computed (no steps, no labels, no events) is NaN.
    * Step-level metrics aggregate by pooling all steps of all episodes; event-level metrics
      (response, recovery) pool all events; episode-level metrics average over episodes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.signal import lfilter

from visnav.eval.records import (
    BRAKE,
    LEFT_ACTIONS,
    N_ACTIONS,
    RIGHT_ACTIONS,
    STEERING_ACTIONS,
    STRAIGHT,
    UNKNOWN_EXPERT_ACTION,
    EpisodeTrace,
)

NAN = float("nan")

DEFAULT_INFRACTION_PENALTIES: dict[str, float] = {
    "pedestrian": 0.50,
    "vehicle": 0.60,
    "static": 0.65,
    "kerb": 0.65,
}
"""CARLA-Leaderboard-style multiplicative penalties per collision kind (kerb counts as static)."""

AGGREGATE_KEYS: tuple[str, ...] = (
    "episodes",
    "nsr",
    "collision_rate",
    "timeout_rate",
    "path_deviation_rate",
    "cte_mean",
    "cte_rms",
    "stability",
    "steering_reversals",
    "decision_time_median_ms",
    "decision_time_p95_ms",
    "planning_time_median_ms",
    "planning_time_p95_ms",
    "response_time_s",
    "response_events",
    "response_events_unanswered",
    "fault_recovery_time_s",
    "faults",
    "faults_unrecovered",
    "accuracy",
    "macro_recall",
    "labelled_steps",
    "value_rmse",
    "value_mae",
    "value_rmse_raw",
    "value_mae_raw",
    "spl",
    "route_completion",
    "collisions_per_km",
    "distance_km",
    "driving_score",
)
"""Keys of the dict returned by :func:`aggregate_metrics`, in a stable order."""


@dataclass(frozen=True)
class MetricConfig:
    """Thresholds and constants of the metrics (the defaults are docs/metrics.md's).

    Attributes:
        deviation_threshold_m: |CTE| above which a step counts as a path deviation.
        fault_cte_m: |CTE| above which the robot is in a fault.
        fault_clearance_m: Clearance below which the robot is in a fault.
        normal_cte_m: |CTE| at or below which the robot may count as recovered.
        normal_clearance_m: Clearance at or above which the robot may count as recovered.
        gamma: Discount factor for the realised return used by the value metrics.
        reversal_max_neutral_gap: Straight/brake steps allowed between two opposite steering
            actions for the pair to still count as a reversal (0 = strictly consecutive).
        response_speed_drop_mps: Speed drop below the speed at obstacle onset that counts as
            an evasive response.
        infraction_penalties: Driving-score penalty coefficient per collision kind.
    """

    deviation_threshold_m: float = 0.5
    fault_cte_m: float = 0.5
    fault_clearance_m: float = 1.0
    normal_cte_m: float = 0.2
    normal_clearance_m: float = 1.0
    gamma: float = 0.99
    reversal_max_neutral_gap: int = 2
    response_speed_drop_mps: float = 0.1
    infraction_penalties: Mapping[str, float] = field(
        default_factory=lambda: dict(DEFAULT_INFRACTION_PENALTIES)
    )


DEFAULT_CONFIG = MetricConfig()


# --------------------------------------------------------------------------- helpers


def _percent(numerator: float, denominator: float) -> float:
    return 100.0 * numerator / denominator if denominator > 0 else NAN


def _finite(values: np.ndarray) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    return values[np.isfinite(values)]


def _clearance_or_inf(clearance: np.ndarray) -> np.ndarray:
    """NaN clearance means "nothing in range": treat it as infinitely far."""
    clearance = np.asarray(clearance, dtype=np.float64)
    return np.where(np.isnan(clearance), np.inf, clearance)


# --------------------------------------------------------------------------- episode outcome


def navigation_success(trace: EpisodeTrace) -> bool:
    """True when the episode reached the goal without collision before the time limit."""
    return bool(trace.success and not trace.collision and not trace.timeout)


def route_completion(trace: EpisodeTrace) -> float:
    """Percentage of the route completed: 100 on success, else max progress / route length."""
    if navigation_success(trace):
        return 100.0
    if trace.n_steps == 0:
        return 0.0
    fraction = float(np.max(trace.route_progress)) / trace.route_length
    return 100.0 * float(np.clip(fraction, 0.0, 1.0))


def spl(trace: EpisodeTrace) -> float:
    """Success weighted by path length, in percent: ``100·S·ℓ / max(ℓ, p)``."""
    if not navigation_success(trace):
        return 0.0
    shortest = trace.shortest_path_length
    return 100.0 * shortest / max(shortest, trace.path_length_driven)


def infraction_penalty(trace: EpisodeTrace, config: MetricConfig = DEFAULT_CONFIG) -> float:
    """Multiplicative infraction penalty: the collision kind's coefficient, or 1."""
    if not trace.collision:
        return 1.0
    return float(config.infraction_penalties[trace.collision_kind or "static"])


def driving_score(trace: EpisodeTrace, config: MetricConfig = DEFAULT_CONFIG) -> float:
    """CARLA-style driving score in percent: route completion × infraction penalty."""
    return route_completion(trace) * infraction_penalty(trace, config)


# --------------------------------------------------------------------------- path following


def deviation_counts(cte: np.ndarray, threshold_m: float = 0.5) -> tuple[int, int]:
    """Number of steps with |CTE| > threshold, and the number of steps."""
    cte = np.asarray(cte, dtype=np.float64)
    return int(np.count_nonzero(np.abs(cte) > threshold_m)), int(cte.size)


def path_deviation_rate(cte: np.ndarray, threshold_m: float = 0.5) -> float:
    """Percentage of decision steps with |CTE| > ``threshold_m``."""
    deviating, steps = deviation_counts(cte, threshold_m)
    return _percent(deviating, steps)


def cte_mean_abs(cte: np.ndarray) -> float:
    """Mean |CTE| in metres (NaN without steps)."""
    cte = np.asarray(cte, dtype=np.float64)
    return float(np.mean(np.abs(cte))) if cte.size else NAN


def cte_rms(cte: np.ndarray) -> float:
    """Root mean square CTE in metres (NaN without steps)."""
    cte = np.asarray(cte, dtype=np.float64)
    return float(np.sqrt(np.mean(cte**2))) if cte.size else NAN


# --------------------------------------------------------------------------- stability


def steering_direction(actions: np.ndarray) -> np.ndarray:
    """+1 for left actions (1, 3), -1 for right actions (2, 4), 0 for straight (0) / brake (5)."""
    actions = np.asarray(actions, dtype=np.int64)
    direction = np.zeros(actions.shape, dtype=np.int64)
    direction[np.isin(actions, sorted(LEFT_ACTIONS))] = 1
    direction[np.isin(actions, sorted(RIGHT_ACTIONS))] = -1
    return direction


def steering_reversal_mask(actions: np.ndarray, max_neutral_gap: int = 2) -> np.ndarray:
    """Boolean mask of the steps at which a steering reversal happens.

    Step ``t`` is a reversal when action ``t`` steers (left or right) in the direction opposite
    to the most recent earlier steering action, and at most ``max_neutral_gap`` neutral
    (straight or brake) steps lie between the two. Step 0 is never a reversal.

    Args:
        actions: Discrete actions, ints in 0..5.
        max_neutral_gap: Neutral steps bridged; 0 counts only strictly consecutive pairs.

    Returns:
        Array of bools, same length as ``actions``.
    """
    direction = steering_direction(actions)
    mask = np.zeros(direction.shape, dtype=bool)
    last_direction, last_index = 0, -1
    for t, d in enumerate(direction):
        if d == 0:
            continue
        gap = t - last_index - 1
        if last_direction == -d and gap <= max_neutral_gap:
            mask[t] = True
        last_direction, last_index = int(d), t
    return mask


def stability_counts(actions: np.ndarray, max_neutral_gap: int = 2) -> tuple[int, int]:
    """Number of steering reversals and the number of transitions (``T - 1``)."""
    actions = np.asarray(actions)
    reversals = int(np.count_nonzero(steering_reversal_mask(actions, max_neutral_gap)))
    return reversals, max(int(actions.size) - 1, 0)


def navigation_stability(actions: np.ndarray, max_neutral_gap: int = 2) -> float:
    """Percentage of decision steps (after the first) without a steering reversal."""
    reversals, transitions = stability_counts(actions, max_neutral_gap)
    return _percent(transitions - reversals, transitions)


# --------------------------------------------------------------------------- timing


def latency_percentiles_ms(latency_s: np.ndarray) -> tuple[float, float]:
    """Median and 95th percentile of finite latencies, in milliseconds (NaN if none)."""
    finite = _finite(latency_s)
    if finite.size == 0:
        return NAN, NAN
    median, p95 = np.percentile(finite * 1000.0, [50.0, 95.0])
    return float(median), float(p95)


@dataclass(frozen=True)
class ResponseEvent:
    """A moving obstacle entering the path corridor, and the robot's response to it.

    Attributes:
        onset_step: First step of the obstacle-in-corridor episode.
        response_step: First step showing an evasive response, None if there was none.
        response_time_s: Simulated seconds from onset to response, NaN if unanswered.
    """

    onset_step: int
    response_step: int | None
    response_time_s: float


def _is_evasive(
    actions: np.ndarray, speed: np.ndarray, step: int, onset_speed: float, speed_drop_mps: float
) -> bool:
    previous = int(actions[step - 1]) if step > 0 else STRAIGHT
    action = int(actions[step])
    changed_to_evasive = action != previous and (action in STEERING_ACTIONS or action == BRAKE)
    slowed = speed[step] <= onset_speed - speed_drop_mps
    return bool(changed_to_evasive or slowed)


def response_events(
    time: np.ndarray,
    actions: np.ndarray,
    speed: np.ndarray,
    obstacle_in_corridor: np.ndarray,
    speed_drop_mps: float = 0.1,
) -> list[ResponseEvent]:
    """Find each moving-obstacle onset and the first evasive response that follows.

    An onset is a step where ``obstacle_in_corridor`` turns True (or is True at step 0). The
    response is the first step ``k`` of that in-corridor stretch, starting at the onset itself,
    whose action is a steering or brake action differing from the previous action (the action
    before step 0 is taken as straight), or whose speed is at least ``speed_drop_mps`` below
    the speed at onset. The response time is ``time[k] - time[onset]``.
    """
    flags = np.asarray(obstacle_in_corridor, dtype=bool)
    events: list[ResponseEvent] = []
    t = 0
    while t < flags.size:
        if not flags[t]:
            t += 1
            continue
        onset, end = t, t
        while end < flags.size and flags[end]:
            end += 1
        response = next(
            (k for k in range(onset, end) if _is_evasive(actions, speed, k, speed[onset], speed_drop_mps)),
            None,
        )
        elapsed = float(time[response] - time[onset]) if response is not None else NAN
        events.append(ResponseEvent(onset, response, elapsed))
        t = end
    return events


@dataclass(frozen=True)
class FaultEvent:
    """A fault (|CTE| or clearance out of bounds) and its recovery.

    Attributes:
        start_step: Step at which the fault began.
        recovered_step: First step back in the normal state, None if never (censored).
        recovery_time_s: Simulated seconds from fault to recovery, NaN if censored.
    """

    start_step: int
    recovered_step: int | None
    recovery_time_s: float


def fault_events(
    time: np.ndarray,
    cte: np.ndarray,
    clearance: np.ndarray,
    config: MetricConfig = DEFAULT_CONFIG,
) -> list[FaultEvent]:
    """Segment an episode into faults and recoveries with hysteresis.

    The robot enters a fault at the first step with ``|CTE| > fault_cte_m`` or
    ``clearance < fault_clearance_m`` and leaves it at the first later step with
    ``|CTE| <= normal_cte_m`` and ``clearance >= normal_clearance_m``; steps in between the two
    bands keep the current state. NaN clearance means nothing in range (no fault).
    """
    abs_cte = np.abs(np.asarray(cte, dtype=np.float64))
    clear = _clearance_or_inf(clearance)
    faulty = (abs_cte > config.fault_cte_m) | (clear < config.fault_clearance_m)
    normal = (abs_cte <= config.normal_cte_m) & (clear >= config.normal_clearance_m)
    events: list[FaultEvent] = []
    start: int | None = None
    for t in range(abs_cte.size):
        if start is None and faulty[t]:
            start = t
        elif start is not None and normal[t]:
            events.append(FaultEvent(start, t, float(time[t] - time[start])))
            start = None
    if start is not None:
        events.append(FaultEvent(start, None, NAN))
    return events


# --------------------------------------------------------------------------- decisions


def confusion_matrix(
    expert_actions: np.ndarray, actions: np.ndarray, n_actions: int = N_ACTIONS
) -> np.ndarray:
    """Counts ``C[i, j]`` of steps with expert action ``i`` and policy action ``j``.

    Steps with an unknown expert action (-1) are skipped.
    """
    expert = np.asarray(expert_actions, dtype=np.int64)
    policy = np.asarray(actions, dtype=np.int64)
    known = expert != UNKNOWN_EXPERT_ACTION
    flat = expert[known] * n_actions + policy[known]
    return np.bincount(flat, minlength=n_actions * n_actions).reshape(n_actions, n_actions)


def accuracy_from_confusion(matrix: np.ndarray) -> float:
    """Percentage of labelled steps where the policy matched the expert."""
    return _percent(float(np.trace(matrix)), float(matrix.sum()))


def macro_recall_from_confusion(matrix: np.ndarray) -> float:
    """Mean per-class recall (percent) over the expert classes that occur at least once."""
    support = matrix.sum(axis=1)
    present = support > 0
    if not np.any(present):
        return NAN
    recalls = np.diag(matrix)[present] / support[present]
    return 100.0 * float(np.mean(recalls))


# --------------------------------------------------------------------------- value


def discounted_returns(rewards: np.ndarray, gamma: float = 0.99) -> np.ndarray:
    """Realised discounted return ``G_t = r_t + γ·G_{t+1}`` within one episode (no bootstrap)."""
    rewards = np.asarray(rewards, dtype=np.float64)
    if rewards.size == 0:
        return rewards.copy()
    # Reverse-time first-order IIR filter: y[n] = x[n] + γ·y[n-1].
    return lfilter([1.0], [1.0, -gamma], rewards[::-1])[::-1].copy()


@dataclass(frozen=True)
class ValueErrors:
    """Critic errors against realised returns.

    Attributes:
        rmse: RMSE divided by the return range (NaN if the range is 0 or no values).
        mae: MAE divided by the return range.
        rmse_raw: RMSE in return units.
        mae_raw: MAE in return units.
        return_range: ``max(G) - min(G)`` over the evaluated steps.
        steps: Number of steps with a finite critic value.
    """

    rmse: float
    mae: float
    rmse_raw: float
    mae_raw: float
    return_range: float
    steps: int


def value_errors(values: np.ndarray, returns: np.ndarray) -> ValueErrors:
    """RMSE / MAE of ``values`` against ``returns``, raw and normalised by the return range.

    Steps with a NaN value are ignored.
    """
    values = np.asarray(values, dtype=np.float64)
    returns = np.asarray(returns, dtype=np.float64)
    known = np.isfinite(values)
    if not np.any(known):
        return ValueErrors(NAN, NAN, NAN, NAN, NAN, 0)
    error = values[known] - returns[known]
    rmse_raw = float(np.sqrt(np.mean(error**2)))
    mae_raw = float(np.mean(np.abs(error)))
    spread = float(np.ptp(returns[known]))
    rmse = rmse_raw / spread if spread > 0 else NAN
    mae = mae_raw / spread if spread > 0 else NAN
    return ValueErrors(rmse, mae, rmse_raw, mae_raw, spread, int(known.sum()))


# --------------------------------------------------------------------------- per episode / suite


def episode_metrics(trace: EpisodeTrace, config: MetricConfig = DEFAULT_CONFIG) -> dict[str, float]:
    """All metrics of one episode as a flat dict (same keys as :func:`aggregate_metrics`)."""
    return aggregate_metrics([trace], config)


def _pooled(traces: Sequence[EpisodeTrace], name: str) -> np.ndarray:
    arrays = [getattr(trace, name) for trace in traces]
    return np.concatenate(arrays) if arrays else np.empty(0)


def _outcome_metrics(traces: Sequence[EpisodeTrace], config: MetricConfig) -> dict[str, float]:
    n = len(traces)
    distance_m = float(sum(trace.path_length_driven for trace in traces))
    collisions = sum(trace.collision for trace in traces)

    def mean_of(per_episode: Callable[[EpisodeTrace], float]) -> float:
        return float(np.mean([per_episode(trace) for trace in traces])) if n else NAN

    return {
        "episodes": float(n),
        "nsr": _percent(sum(navigation_success(trace) for trace in traces), n),
        "collision_rate": _percent(collisions, n),
        "timeout_rate": _percent(sum(trace.timeout for trace in traces), n),
        "spl": mean_of(spl),
        "route_completion": mean_of(route_completion),
        "driving_score": mean_of(lambda trace: driving_score(trace, config)),
        "distance_km": distance_m / 1000.0,
        "collisions_per_km": collisions / (distance_m / 1000.0) if distance_m > 0 else NAN,
    }


def _path_metrics(traces: Sequence[EpisodeTrace], config: MetricConfig) -> dict[str, float]:
    cte = _pooled(traces, "cte")
    reversals = transitions = 0
    for trace in traces:
        r, n = stability_counts(trace.action, config.reversal_max_neutral_gap)
        reversals, transitions = reversals + r, transitions + n
    return {
        "path_deviation_rate": path_deviation_rate(cte, config.deviation_threshold_m),
        "cte_mean": cte_mean_abs(cte),
        "cte_rms": cte_rms(cte),
        "stability": _percent(transitions - reversals, transitions),
        "steering_reversals": float(reversals),
    }


def _timing_metrics(traces: Sequence[EpisodeTrace], config: MetricConfig) -> dict[str, float]:
    decision_median, decision_p95 = latency_percentiles_ms(_pooled(traces, "decision_latency_s"))
    planning_median, planning_p95 = latency_percentiles_ms(_pooled(traces, "planning_latency_s"))
    responses = [
        event
        for trace in traces
        for event in response_events(
            trace.time, trace.action, trace.speed, trace.obstacle_in_corridor, config.response_speed_drop_mps
        )
    ]
    faults = [
        event for trace in traces for event in fault_events(trace.time, trace.cte, trace.clearance, config)
    ]
    answered = [event.response_time_s for event in responses if event.response_step is not None]
    recovered = [event.recovery_time_s for event in faults if event.recovered_step is not None]
    return {
        "decision_time_median_ms": decision_median,
        "decision_time_p95_ms": decision_p95,
        "planning_time_median_ms": planning_median,
        "planning_time_p95_ms": planning_p95,
        "response_time_s": float(np.mean(answered)) if answered else NAN,
        "response_events": float(len(responses)),
        "response_events_unanswered": float(len(responses) - len(answered)),
        "fault_recovery_time_s": float(np.mean(recovered)) if recovered else NAN,
        "faults": float(len(faults)),
        "faults_unrecovered": float(len(faults) - len(recovered)),
    }


def _decision_metrics(traces: Sequence[EpisodeTrace], config: MetricConfig) -> dict[str, float]:
    matrix = suite_confusion_matrix(traces)
    returns = (
        np.concatenate([discounted_returns(trace.reward, config.gamma) for trace in traces])
        if traces
        else np.empty(0)
    )
    errors = value_errors(_pooled(traces, "value"), returns)
    return {
        "accuracy": accuracy_from_confusion(matrix),
        "macro_recall": macro_recall_from_confusion(matrix),
        "labelled_steps": float(matrix.sum()),
        "value_rmse": errors.rmse,
        "value_mae": errors.mae,
        "value_rmse_raw": errors.rmse_raw,
        "value_mae_raw": errors.mae_raw,
    }


def suite_confusion_matrix(traces: Iterable[EpisodeTrace]) -> np.ndarray:
    """The 6×6 confusion matrix (rows expert action, columns policy action) over all steps."""
    traces = list(traces)
    return confusion_matrix(_pooled(traces, "expert_action").astype(np.int64), _pooled(traces, "action"))


def aggregate_metrics(
    traces: Iterable[EpisodeTrace], config: MetricConfig = DEFAULT_CONFIG
) -> dict[str, float]:
    """Aggregate every metric over a list of episodes (typically one suite).

    Args:
        traces: The episodes.
        config: Metric thresholds.

    Returns:
        A flat dict of floats with the keys of :data:`AGGREGATE_KEYS`, NaN where a metric cannot
        be computed. The confusion matrix is returned by :func:`suite_confusion_matrix`.
    """
    traces = list(traces)
    merged: dict[str, float] = {}
    for part in (_outcome_metrics, _path_metrics, _timing_metrics, _decision_metrics):
        merged.update(part(traces, config))
    return {key: float(merged[key]) for key in AGGREGATE_KEYS}


def group_traces(
    traces: Iterable[EpisodeTrace], keys: Sequence[str] = ("algo", "suite")
) -> dict[tuple[Any, ...], list[EpisodeTrace]]:
    """Group traces by the given attribute names (e.g. ``("algo", "suite", "seed")``).

    Returns:
        An insertion-ordered dict from key tuples to the traces of that group.
    """
    groups: dict[tuple[Any, ...], list[EpisodeTrace]] = {}
    for trace in traces:
        groups.setdefault(tuple(getattr(trace, key) for key in keys), []).append(trace)
    return groups


def aggregate_by(
    traces: Iterable[EpisodeTrace],
    keys: Sequence[str] = ("algo", "suite"),
    config: MetricConfig = DEFAULT_CONFIG,
) -> list[dict[str, Any]]:
    """One row per group: the group's key values followed by its aggregate metrics.

    The rows can be written directly with :func:`visnav.eval.tables.write_table`.
    """
    rows = []
    for group_key, members in group_traces(traces, keys).items():
        row: dict[str, Any] = dict(zip(keys, group_key, strict=True))
        row.update(aggregate_metrics(members, config))
        rows.append(row)
    return rows


def seed_scores(
    traces: Iterable[EpisodeTrace],
    metric: str,
    group_key: str = "algo",
    task_key: str | None = "suite",
    config: MetricConfig = DEFAULT_CONFIG,
) -> dict[Any, np.ndarray]:
    """Per-seed metric values per group: the input of :mod:`visnav.eval.statistics`.

    Seeds are the unit of analysis: for each group (e.g. algorithm) the metric is aggregated
    over the episodes of each (seed, task) cell.

    Args:
        traces: The episodes.
        metric: A key of :data:`AGGREGATE_KEYS`, e.g. ``"nsr"``.
        group_key: Trace attribute defining the compared groups.
        task_key: Trace attribute defining the tasks (bootstrap strata), or None for one task.
        config: Metric thresholds.

    Returns:
        ``{group: array (n_seeds, n_tasks)}`` with seeds and tasks in sorted order.

    Raises:
        KeyError: For an unknown metric.
        ValueError: If a group lacks a (seed, task) cell, i.e. one of its seeds was not
            evaluated on one of its tasks.
    """
    if metric not in AGGREGATE_KEYS:
        raise KeyError(f"unknown metric {metric!r}; choose from {AGGREGATE_KEYS}")
    cells = group_traces(traces, (group_key, "seed", task_key) if task_key else (group_key, "seed"))
    out: dict[Any, np.ndarray] = {}
    for group in dict.fromkeys(key[0] for key in cells):
        seeds = sorted({key[1] for key in cells if key[0] == group})
        tasks = sorted({key[2] for key in cells if key[0] == group}) if task_key else [None]
        table = np.empty((len(seeds), len(tasks)))
        for i, seed in enumerate(seeds):
            for j, task in enumerate(tasks):
                cell_key = (group, seed, task) if task_key else (group, seed)
                if cell_key not in cells:
                    raise ValueError(f"{group_key}={group!r} has no episodes for seed={seed}, task={task!r}")
                table[i, j] = aggregate_metrics(cells[cell_key], config)[metric]
        out[group] = table
    return out


EPISODE_ID_KEYS: tuple[str, ...] = ("algo", "seed", "suite", "split", "scenario_id")


def episode_rows(
    traces: Iterable[EpisodeTrace], config: MetricConfig = DEFAULT_CONFIG
) -> list[dict[str, Any]]:
    """One row per episode: its identifiers (:data:`EPISODE_ID_KEYS`) and :func:`episode_metrics`."""
    rows = []
    for trace in traces:
        row: dict[str, Any] = {key: getattr(trace, key) for key in EPISODE_ID_KEYS}
        row.update(episode_metrics(trace, config))
        rows.append(row)
    return rows
