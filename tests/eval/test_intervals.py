"""Episode-bootstrap intervals: the resampled metric is the pooled one, and the interval holds the value."""

from __future__ import annotations

import numpy as np
import pytest

from tests.eval.conftest import build_trace
from visnav.eval.intervals import SUPPORTED, _weighted_median, episode_bootstrap, point_values
from visnav.eval.metrics import aggregate_metrics


def _episodes(n: int = 12) -> list:
    rng = np.random.default_rng(3)
    traces = []
    for k in range(n):
        steps = 5 + 3 * k  # unequal lengths: step-pooled metrics weigh long episodes more
        crashed = k % 4 == 1
        traces.append(build_trace(
            cte=rng.normal(0.0, 0.2 + 0.1 * (k % 3), steps), action=rng.integers(0, 6, steps),
            success=not crashed and k % 5 != 2, collision=crashed, timeout=not crashed and k % 5 == 2,
            collision_kind="static" if crashed else None, path_length_driven=10.0 + k,
            decision_latency_s=rng.uniform(1e-4, 3e-3, steps),
            planning_latency_s=np.full(steps, np.nan) if k % 2 else rng.uniform(1e-4, 2e-3, steps)))
    return traces


def test_every_episode_once_gives_the_pooled_metrics():
    traces = _episodes()
    pooled = aggregate_metrics(traces)
    assert point_values(traces) == pytest.approx({m: pooled[m] for m in SUPPORTED}, rel=1e-12)


def test_weighted_median_is_the_median_of_the_repeated_values():
    values = np.array([0.5, 1.0, 2.0, 7.0, 9.0])
    for counts in ([1, 1, 1, 1, 1], [0, 2, 1, 0, 1], [3, 0, 0, 1, 0], [0, 0, 0, 0, 2]):
        repeated = np.repeat(values, counts)
        assert _weighted_median(values, np.array(counts, dtype=float)) == pytest.approx(np.percentile(repeated, 50))


def test_intervals_hold_the_value_narrow_with_more_episodes_and_repeat():
    traces = _episodes()
    value = aggregate_metrics(traces)
    spans = episode_bootstrap(traces, resamples=500)
    for m in SUPPORTED:
        low, high = spans[m]
        assert low <= value[m] <= high, m
    assert spans["nsr"][1] - spans["nsr"][0] > 10  # 12 episodes: a wide interval
    assert episode_bootstrap(traces, resamples=500) == spans  # seeded
    many = episode_bootstrap(traces * 8, ["nsr"], resamples=500)["nsr"]
    assert many[1] - many[0] < spans["nsr"][1] - spans["nsr"][0]
    assert all(np.isnan(v) for v in episode_bootstrap(traces[:1], ["nsr"])["nsr"])
    with pytest.raises(KeyError, match="accuracy"):
        episode_bootstrap(traces, ["accuracy"])
