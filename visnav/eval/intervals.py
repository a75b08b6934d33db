"""Confidence intervals of one agent's metrics over its episodes: a percentile bootstrap in which the
episodes are resampled with replacement and every metric is recomputed from the resampled episodes.

Resampling whole episodes keeps the steps of an episode together (they are not independent), so a
step-pooled metric such as ``path_deviation_rate`` gets an honest interval too. Where
:mod:`visnav.eval.statistics` treats training seeds as the unit, here the unit is the episode: the
interval says how much the figure would move on another draw of scenarios of the same kind, for
this one policy.

A resample is a vector of counts (how often each episode was drawn); each supported metric is a
weighted form of its pooled definition in :mod:`visnav.eval.metrics`, so with every count 1 it
gives exactly :func:`~visnav.eval.metrics.aggregate_metrics`' value (tested).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from visnav.eval.metrics import DEFAULT_CONFIG, MetricConfig, aggregate_metrics, deviation_counts, stability_counts
from visnav.eval.records import EpisodeTrace

EPISODE_MEANS = ("nsr", "collision_rate", "timeout_rate", "spl", "route_completion", "driving_score")
"""Metrics that are a mean over episodes (a rate over episodes is the mean of 0 / 100 per episode)."""
STEP_MEDIANS = {"decision_time_median_ms": "decision_latency_s", "planning_time_median_ms": "planning_latency_s"}
"""Medians over all steps' latencies, in ms, and the trace field each pools."""
SUPPORTED = (*EPISODE_MEANS, "path_deviation_rate", "cte_rms", "stability", *STEP_MEDIANS)
"""The metrics :func:`episode_bootstrap` gives intervals for."""


class _Pieces:
    """Per-episode parts of every supported metric, from which any resample's value follows."""

    def __init__(self, traces: Sequence[EpisodeTrace], config: MetricConfig) -> None:
        per_episode = [aggregate_metrics([t], config) for t in traces]
        self.means = {m: np.nan_to_num([e[m] for e in per_episode]) for m in EPISODE_MEANS}
        counts = np.array([deviation_counts(t.cte, config.deviation_threshold_m) for t in traces], dtype=np.float64)
        self.deviating, self.steps = counts[:, 0], counts[:, 1]
        self.cte_sq = np.array([float(np.sum(np.asarray(t.cte, dtype=np.float64) ** 2)) for t in traces])
        turns = np.array([stability_counts(t.action, config.reversal_max_neutral_gap) for t in traces],
                         dtype=np.float64)
        self.reversals, self.transitions = turns[:, 0], turns[:, 1]
        self.latencies = {}
        for metric, field in STEP_MEDIANS.items():
            values = [np.asarray(getattr(t, field), dtype=np.float64) for t in traces]
            owner = np.concatenate([np.full(v.size, k) for k, v in enumerate(values)]) if values else np.empty(0, int)
            pooled = np.concatenate(values) if values else np.empty(0)
            keep = np.isfinite(pooled)
            order = np.argsort(pooled[keep], kind="stable")
            self.latencies[metric] = (pooled[keep][order] * 1000.0, owner[keep][order].astype(np.int64))

    def values(self, weights: np.ndarray) -> dict[str, float]:
        """Every supported metric of the episodes drawn ``weights[k]`` times each."""
        def ratio(numerator: float, denominator: float, scale: float = 100.0) -> float:
            return scale * numerator / denominator if denominator > 0 else float("nan")

        n = weights.sum()
        out = {m: ratio(weights @ v, n, 1.0) for m, v in self.means.items()}
        steps = weights @ self.steps
        out["path_deviation_rate"] = ratio(weights @ self.deviating, steps)
        out["cte_rms"] = float(np.sqrt(ratio(weights @ self.cte_sq, steps, 1.0)))
        transitions = weights @ self.transitions
        out["stability"] = ratio(transitions - weights @ self.reversals, transitions)
        for metric, (sorted_ms, owner) in self.latencies.items():
            out[metric] = _weighted_median(sorted_ms, weights[owner])
        return out


def _weighted_median(sorted_values: np.ndarray, counts: np.ndarray) -> float:
    """``np.percentile(v, 50)`` of the sorted values, each repeated ``counts`` times (linear interpolation)."""
    total = int(counts.sum())
    if total == 0:
        return float("nan")
    cumulative = np.cumsum(counts)
    position = 0.5 * (total - 1)
    lo, hi = np.searchsorted(cumulative, [np.floor(position), np.ceil(position)], side="right")
    return float(sorted_values[lo] + (position - np.floor(position)) * (sorted_values[hi] - sorted_values[lo]))


def point_values(traces: Sequence[EpisodeTrace], config: MetricConfig = DEFAULT_CONFIG) -> dict[str, float]:
    """The supported metrics computed the way the bootstrap does, with every episode once."""
    return _Pieces(traces, config).values(np.ones(len(traces)))


def episode_bootstrap(traces: Sequence[EpisodeTrace], metrics: Sequence[str] = SUPPORTED,
                      confidence: float = 0.95, resamples: int = 2000, seed: int = 0,
                      config: MetricConfig = DEFAULT_CONFIG) -> dict[str, tuple[float, float]]:
    """Percentile-bootstrap intervals of ``metrics`` over the episodes (seeded, so a rerun gives the same).

    Args:
        traces: one agent's episodes.
        metrics: names from :data:`SUPPORTED`.
        confidence: the interval's coverage.
        resamples: bootstrap resamples.
        seed: seed of the resampling.
        config: the metric settings.

    Returns:
        ``{metric: (low, high)}``; ``(nan, nan)`` for a metric with no finite resample (e.g. a planning
        time of a policy that does not plan) and for fewer than two episodes.

    Raises:
        KeyError: a metric outside :data:`SUPPORTED`.
    """
    unknown = [m for m in metrics if m not in SUPPORTED]
    if unknown:
        raise KeyError(f"no episode bootstrap for {unknown} (supported: {', '.join(SUPPORTED)})")
    nan = (float("nan"), float("nan"))
    if len(traces) < 2:
        return {m: nan for m in metrics}
    pieces = _Pieces(traces, config)
    draws = np.random.default_rng(seed).multinomial(len(traces), np.full(len(traces), 1 / len(traces)),
                                                    size=resamples).astype(np.float64)
    samples = [pieces.values(w) for w in draws]
    tail = 100 * (1 - confidence) / 2
    out = {}
    for metric in metrics:
        values = np.array([s[metric] for s in samples])
        values = values[np.isfinite(values)]
        out[metric] = tuple(float(v) for v in np.percentile(values, [tail, 100 - tail])) if values.size else nan
    return out
