"""Statistics over training seeds: ANOVA + Tukey HSD, IQM with stratified-bootstrap CIs, and
probability of improvement.

Seeds are the unit of analysis: every score passed in here is one number per training seed
(and, for the bootstrap estimators, per task, e.g. per suite). Build such inputs with
:func:`visnav.eval.metrics.seed_scores`.

The interval estimates follow the approach of Agarwal et al. (2021), "Deep Reinforcement
Learning at the Edge of the Statistical Precipice" (the ``rliable`` library), implemented
here on :func:`scipy.stats.bootstrap` and NumPy, because ``rliable`` 1.2.0 imports ``arch``,
which fails to import beside pandas 3. Everything is seeded and deterministic.

Score layout: a 1-D array is ``(n_seeds,)`` (a single task); a 2-D array is
``(n_seeds, n_tasks)``. The stratified bootstrap resamples seeds with replacement independently
within each task column.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from itertools import combinations
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike
from scipy import stats

DEFAULT_RESAMPLES = 2000
DEFAULT_SEED = 0

# --------------------------------------------------------------------------- ANOVA / Tukey


@dataclass(frozen=True)
class AnovaResult:
    """One-way ANOVA of a metric across groups.

    Attributes:
        f_statistic: F statistic.
        p_value: p-value of the F test.
        df_between: Degrees of freedom between groups (k - 1).
        df_within: Degrees of freedom within groups (N - k).
        eta_squared: Effect size, between-group sum of squares / total sum of squares.
        n_groups: Number of groups k.
        n_observations: Total number of observations N (seeds summed over groups).
    """

    f_statistic: float
    p_value: float
    df_between: int
    df_within: int
    eta_squared: float
    n_groups: int
    n_observations: int

    def as_row(self) -> dict[str, float]:
        """This result as a flat row dict for :mod:`visnav.eval.tables`."""
        return asdict(self)


def _one_dimensional_groups(groups: Mapping[Any, ArrayLike]) -> dict[Any, np.ndarray]:
    if len(groups) < 2:
        raise ValueError("need at least two groups")
    out = {}
    for name, values in groups.items():
        array = np.asarray(values, dtype=np.float64)
        if array.ndim != 1:
            raise ValueError(f"group {name!r}: expected a 1-D array of per-seed scores, got {array.shape}")
        if array.size < 2:
            raise ValueError(f"group {name!r}: need at least two seeds, got {array.size}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"group {name!r}: scores contain NaN or inf")
        out[name] = array
    return out


def one_way_anova(groups: Mapping[Any, ArrayLike]) -> AnovaResult:
    """One-way ANOVA (:func:`scipy.stats.f_oneway`) of per-seed scores across groups.

    Args:
        groups: ``{group name: per-seed scores (1-D)}``, at least two groups of >= 2 seeds.

    Returns:
        The :class:`AnovaResult`; F and p are NaN when every group is constant.
    """
    arrays = _one_dimensional_groups(groups)
    samples = list(arrays.values())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=stats.ConstantInputWarning)
        warnings.simplefilter("ignore", category=RuntimeWarning)
        result = stats.f_oneway(*samples)
    pooled = np.concatenate(samples)
    grand_mean = pooled.mean()
    ss_between = sum(s.size * (s.mean() - grand_mean) ** 2 for s in samples)
    ss_total = float(np.sum((pooled - grand_mean) ** 2))
    return AnovaResult(
        f_statistic=float(result.statistic),
        p_value=float(result.pvalue),
        df_between=len(samples) - 1,
        df_within=int(pooled.size - len(samples)),
        eta_squared=float(ss_between / ss_total) if ss_total > 0 else float("nan"),
        n_groups=len(samples),
        n_observations=int(pooled.size),
    )


def tukey_hsd(groups: Mapping[Any, ArrayLike], alpha: float = 0.05) -> pd.DataFrame:
    """Tukey HSD pairwise comparisons (:func:`scipy.stats.tukey_hsd`; Tukey-Kramer if unequal n).

    Args:
        groups: ``{group name: per-seed scores (1-D)}``.
        alpha: Family-wise significance level for ``reject`` and the confidence intervals.

    Returns:
        A tidy table, one row per unordered pair in the groups' order, with columns
        ``group1, group2, mean1, mean2, mean_diff`` (= mean2 - mean1, as statsmodels),
        ``p_adj, ci_low, ci_high`` (of mean_diff, at ``1 - alpha``) and ``reject``.
    """
    arrays = _one_dimensional_groups(groups)
    names = list(arrays)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)
        result = stats.tukey_hsd(*arrays.values())
        interval = result.confidence_interval(confidence_level=1.0 - alpha)
    rows = []
    for i, j in combinations(range(len(names)), 2):
        p_value = float(result.pvalue[i, j])
        rows.append(
            {
                "group1": names[i],
                "group2": names[j],
                "mean1": float(arrays[names[i]].mean()),
                "mean2": float(arrays[names[j]].mean()),
                "mean_diff": float(-result.statistic[i, j]),
                "p_adj": p_value,
                "ci_low": float(-interval.high[i, j]),
                "ci_high": float(-interval.low[i, j]),
                "reject": bool(p_value < alpha),
            }
        )
    return pd.DataFrame(rows, columns=list(rows[0]))


def anova_table(metric_groups: Mapping[str, Mapping[Any, ArrayLike]]) -> pd.DataFrame:
    """ANOVA of several metrics at once (the paper's Table 5 layout).

    Args:
        metric_groups: ``{metric name: {group name: per-seed scores}}``.

    Returns:
        One row per metric: ``metric`` plus the :class:`AnovaResult` fields.
    """
    rows = [{"metric": metric, **one_way_anova(groups).as_row()} for metric, groups in metric_groups.items()]
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- point estimates


def _as_score_matrix(scores: ArrayLike, name: str = "scores") -> np.ndarray:
    matrix = np.asarray(scores, dtype=np.float64)
    if matrix.ndim == 1:
        matrix = matrix[:, None]
    if matrix.ndim != 2 or matrix.shape[0] == 0 or matrix.shape[1] == 0:
        raise ValueError(f"{name}: expected (n_seeds,) or (n_seeds, n_tasks), got shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)):
        raise ValueError(f"{name}: scores contain NaN or inf")
    return matrix


def _trimmed_mean_last_axis(values: np.ndarray, proportion: float) -> np.ndarray:
    """Mean after dropping ``floor(proportion * n)`` values from each end of the last axis."""
    n = values.shape[-1]
    cut = int(np.floor(proportion * n))
    ordered = np.sort(values, axis=-1)
    return ordered[..., cut : n - cut].mean(axis=-1)


def interquartile_mean(scores: ArrayLike) -> float:
    """IQM: the mean of the middle 50 % of all (seed, task) scores pooled together.

    ``floor(n / 4)`` scores are dropped at each end of the sorted pooled scores, which equals
    ``scipy.stats.trim_mean(scores, 0.25, axis=None)``.
    """
    return float(_trimmed_mean_last_axis(_as_score_matrix(scores).reshape(-1), 0.25))


def _pooled_statistic(reducer: Callable[[np.ndarray], np.ndarray]) -> Callable[..., np.ndarray]:
    """Vectorised bootstrap statistic: pool the task samples on the last axis, then reduce."""

    def statistic(*task_samples: np.ndarray, axis: int = -1) -> np.ndarray:
        pooled = np.concatenate([np.moveaxis(s, axis, -1) for s in task_samples], axis=-1)
        return reducer(pooled)

    return statistic


AGGREGATES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "iqm": lambda pooled: _trimmed_mean_last_axis(pooled, 0.25),
    "mean": lambda pooled: pooled.mean(axis=-1),
    "median": lambda pooled: np.median(pooled, axis=-1),
}
"""Aggregate estimators over pooled (seed, task) scores, vectorised over leading axes."""


# --------------------------------------------------------------------------- bootstrap


@dataclass(frozen=True)
class IntervalEstimate:
    """A point estimate with its stratified-bootstrap confidence interval.

    Attributes:
        estimate: The statistic on the observed scores.
        ci_low: Lower CI bound (NaN when a task has fewer than two seeds).
        ci_high: Upper CI bound.
        confidence_level: E.g. 0.95.
        n_seeds: Seeds per task (the largest, if tasks differ).
        n_tasks: Number of tasks (bootstrap strata).
    """

    estimate: float
    ci_low: float
    ci_high: float
    confidence_level: float
    n_seeds: int
    n_tasks: int


def _stratified_bootstrap_ci(
    task_samples: Sequence[np.ndarray],
    statistic: Callable[..., np.ndarray],
    confidence_level: float,
    n_resamples: int,
    seed: int,
    method: str,
) -> tuple[float, float]:
    if min(sample.size for sample in task_samples) < 2:
        return float("nan"), float("nan")
    if all(np.ptp(sample) == 0 for sample in task_samples):
        point = float(statistic(*task_samples))
        return point, point
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=stats.DegenerateDataWarning)
        warnings.simplefilter("ignore", category=RuntimeWarning)
        result = stats.bootstrap(
            tuple(task_samples),
            statistic,
            n_resamples=n_resamples,
            vectorized=True,
            confidence_level=confidence_level,
            method=method,
            rng=np.random.default_rng(seed),
        )
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def aggregate_interval(
    scores: ArrayLike,
    aggregate: str = "iqm",
    confidence_level: float = 0.95,
    n_resamples: int = DEFAULT_RESAMPLES,
    seed: int = DEFAULT_SEED,
    method: str = "percentile",
) -> IntervalEstimate:
    """An aggregate (IQM by default) with a stratified-bootstrap confidence interval.

    Args:
        scores: ``(n_seeds,)`` or ``(n_seeds, n_tasks)`` per-seed scores.
        aggregate: ``"iqm"``, ``"mean"`` or ``"median"`` of the pooled scores.
        confidence_level: Two-sided level, default 95 %.
        n_resamples: Bootstrap resamples.
        seed: Seed of the bootstrap generator (same seed, same interval).
        method: ``"percentile"`` (as ``rliable``), ``"basic"`` or ``"BCa"``.

    Returns:
        The :class:`IntervalEstimate`.
    """
    matrix = _as_score_matrix(scores)
    statistic = _pooled_statistic(AGGREGATES[aggregate])
    task_samples = [matrix[:, j] for j in range(matrix.shape[1])]
    low, high = _stratified_bootstrap_ci(task_samples, statistic, confidence_level, n_resamples, seed, method)
    return IntervalEstimate(
        estimate=float(statistic(*task_samples)),
        ci_low=low,
        ci_high=high,
        confidence_level=confidence_level,
        n_seeds=matrix.shape[0],
        n_tasks=matrix.shape[1],
    )


def iqm_interval(scores: ArrayLike, **kwargs: Any) -> IntervalEstimate:
    """IQM with a 95 % stratified-bootstrap CI; keyword arguments as :func:`aggregate_interval`."""
    return aggregate_interval(scores, aggregate="iqm", **kwargs)


def interval_table(
    scores_by_group: Mapping[Any, ArrayLike],
    aggregates: Sequence[str] = ("iqm", "mean", "median"),
    **kwargs: Any,
) -> pd.DataFrame:
    """Tidy table: one row per (group, aggregate) with estimate and CI.

    Each group's bootstrap uses the same ``seed`` so results are reproducible.
    """
    rows = []
    for group, scores in scores_by_group.items():
        for aggregate in aggregates:
            est = aggregate_interval(scores, aggregate=aggregate, **kwargs)
            rows.append({"group": group, "aggregate": aggregate, **asdict(est)})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- probability of improvement


def _pairwise_win_rate(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) + 0.5 P(X = Y) along the last axis of both, vectorised over leading axes."""
    difference = x[..., :, None] - y[..., None, :]
    wins = (difference > 0).astype(np.float64) + 0.5 * (difference == 0)
    return wins.mean(axis=(-2, -1))


def probability_of_improvement(
    scores_x: ArrayLike,
    scores_y: ArrayLike,
    confidence_level: float = 0.95,
    n_resamples: int = DEFAULT_RESAMPLES,
    seed: int = DEFAULT_SEED,
    method: str = "percentile",
) -> IntervalEstimate:
    """Probability that algorithm X beats Y on a random task, with a stratified-bootstrap CI.

    ``P(X > Y) = (1/K) Σ_k (1/(N M)) Σ_i Σ_j S(x_ik, y_jk)`` with ``S = 1`` if ``x > y``,
    ``1/2`` if equal, ``0`` otherwise (the normalised Mann-Whitney U per task, averaged over
    the K tasks). Seeds of X and Y are resampled independently within each task.

    Args:
        scores_x: ``(N,)`` or ``(N, K)`` per-seed scores of X (higher is better).
        scores_y: ``(M,)`` or ``(M, K)`` per-seed scores of Y, same tasks.
        confidence_level: Two-sided level.
        n_resamples: Bootstrap resamples.
        seed: Bootstrap generator seed.
        method: Bootstrap CI method.

    Returns:
        The :class:`IntervalEstimate` (``n_seeds`` is the larger of N and M).
    """
    x = _as_score_matrix(scores_x, "scores_x")
    y = _as_score_matrix(scores_y, "scores_y")
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"task counts differ: {x.shape[1]} vs {y.shape[1]}")
    n_tasks = x.shape[1]

    def statistic(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        moved = [np.moveaxis(s, axis, -1) for s in samples]
        per_task = [_pairwise_win_rate(moved[k], moved[n_tasks + k]) for k in range(n_tasks)]
        return np.mean(per_task, axis=0)

    samples = [x[:, k] for k in range(n_tasks)] + [y[:, k] for k in range(n_tasks)]
    low, high = _stratified_bootstrap_ci(samples, statistic, confidence_level, n_resamples, seed, method)
    return IntervalEstimate(
        estimate=float(statistic(*samples)),
        ci_low=low,
        ci_high=high,
        confidence_level=confidence_level,
        n_seeds=max(x.shape[0], y.shape[0]),
        n_tasks=n_tasks,
    )


def probability_of_improvement_table(
    scores_by_group: Mapping[Any, ArrayLike],
    pairs: Sequence[tuple[Any, Any]] | None = None,
    **kwargs: Any,
) -> pd.DataFrame:
    """Tidy table of P(X > Y) with CIs for the given ordered pairs (default: all ordered pairs)."""
    names = list(scores_by_group)
    chosen = pairs if pairs is not None else [(a, b) for a in names for b in names if a != b]
    rows = []
    for x_name, y_name in chosen:
        est = probability_of_improvement(scores_by_group[x_name], scores_by_group[y_name], **kwargs)
        rows.append({"group_x": x_name, "group_y": y_name, **asdict(est)})
    return pd.DataFrame(rows)
