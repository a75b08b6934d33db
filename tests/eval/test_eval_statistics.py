"""Statistics cross-checked against SciPy / statsmodels on fixed data."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from statsmodels.stats.multicomp import pairwise_tukeyhsd

from visnav.eval.statistics import (
    aggregate_interval,
    anova_table,
    interquartile_mean,
    interval_table,
    iqm_interval,
    one_way_anova,
    probability_of_improvement,
    probability_of_improvement_table,
    tukey_hsd,
)


@pytest.fixture(scope="module")
def nsr_by_algo() -> dict[str, np.ndarray]:
    """Per-seed NSR (%) of three algorithms, fixed numbers (unequal seed counts)."""
    return {
        "improved-reinforce": np.array([92.5, 93.0, 91.0, 94.5, 92.0]),
        "reinforce": np.array([91.0, 92.5, 90.0, 93.0, 89.5]),
        "dqn": np.array([81.0, 83.5, 80.0, 79.5, 82.0, 84.0]),
    }


def test_anova_matches_scipy_and_hand_computation(nsr_by_algo):
    result = one_way_anova(nsr_by_algo)
    reference = stats.f_oneway(*nsr_by_algo.values())
    assert result.f_statistic == pytest.approx(reference.statistic, rel=1e-12)
    assert result.p_value == pytest.approx(reference.pvalue, rel=1e-9)
    groups = list(nsr_by_algo.values())
    pooled = np.concatenate(groups)
    ss_between = sum(g.size * (g.mean() - pooled.mean()) ** 2 for g in groups)
    ss_within = sum(((g - g.mean()) ** 2).sum() for g in groups)
    assert result.df_between == 2 and result.df_within == 13 and result.n_observations == 16
    assert result.f_statistic == pytest.approx((ss_between / 2) / (ss_within / 13), rel=1e-12)
    assert result.eta_squared == pytest.approx(ss_between / (ss_between + ss_within), rel=1e-12)
    assert result.p_value < 1e-6


def test_anova_no_difference_and_input_checks():
    same = {"a": [1.0, 2.0, 3.0], "b": [1.0, 2.0, 3.0]}
    result = one_way_anova(same)
    assert result.f_statistic == pytest.approx(0.0) and result.p_value == pytest.approx(1.0)
    constant = one_way_anova({"a": [1.0, 1.0], "b": [1.0, 1.0]})
    assert math.isnan(constant.f_statistic)
    with pytest.raises(ValueError, match="two groups"):
        one_way_anova({"a": [1.0, 2.0]})
    with pytest.raises(ValueError, match="two seeds"):
        one_way_anova({"a": [1.0], "b": [1.0, 2.0]})
    with pytest.raises(ValueError, match="NaN"):
        one_way_anova({"a": [1.0, np.nan], "b": [1.0, 2.0]})
    with pytest.raises(ValueError, match="1-D"):
        one_way_anova({"a": [[1.0, 2.0]], "b": [1.0, 2.0]})


def test_anova_table_rows(nsr_by_algo):
    table = anova_table({"nsr": nsr_by_algo, "stability": {k: v * 0.9 + 1 for k, v in nsr_by_algo.items()}})
    assert list(table["metric"]) == ["nsr", "stability"]
    assert table.loc[0, "f_statistic"] == pytest.approx(table.loc[1, "f_statistic"], rel=1e-9)


def test_tukey_matches_statsmodels(nsr_by_algo):
    table = tukey_hsd(nsr_by_algo)
    endog = np.concatenate(list(nsr_by_algo.values()))
    labels = np.concatenate([[name] * len(v) for name, v in nsr_by_algo.items()])
    reference = pairwise_tukeyhsd(endog, labels, alpha=0.05)
    ref_names = reference.groupsunique.tolist()
    ref_pairs = [
        (ref_names[i], ref_names[j]) for i, j in zip(*np.triu_indices(len(ref_names), 1), strict=True)
    ]
    assert len(table) == 3
    for row in table.itertuples():
        if (row.group1, row.group2) in ref_pairs:
            k, sign = ref_pairs.index((row.group1, row.group2)), 1.0
        else:
            k, sign = ref_pairs.index((row.group2, row.group1)), -1.0
        assert row.mean_diff == pytest.approx(sign * reference.meandiffs[k], rel=1e-9)
        assert row.mean_diff == pytest.approx(row.mean2 - row.mean1, rel=1e-12)
        # statsmodels approximates the studentized-range distribution; SciPy integrates it.
        assert row.p_adj == pytest.approx(reference.pvalues[k], rel=2e-2, abs=1e-4)
        low, high = sorted(sign * reference.confint[k])
        assert row.ci_low == pytest.approx(low, rel=1e-3)
        assert row.ci_high == pytest.approx(high, rel=1e-3)
        assert row.reject == bool(reference.reject[k])
    by_pair = {(r.group1, r.group2): r for r in table.itertuples()}
    assert not by_pair[("improved-reinforce", "reinforce")].reject
    assert by_pair[("improved-reinforce", "dqn")].reject
    assert by_pair[("improved-reinforce", "dqn")].mean_diff < 0


def test_tukey_p_values_equal_scipy(nsr_by_algo):
    table = tukey_hsd(nsr_by_algo)
    reference = stats.tukey_hsd(*nsr_by_algo.values())
    np.testing.assert_allclose(
        table["p_adj"], [reference.pvalue[0, 1], reference.pvalue[0, 2], reference.pvalue[1, 2]], rtol=1e-12
    )


@pytest.mark.parametrize("shape", [(10,), (5, 3), (7, 2), (4, 4), (3,), (9, 5)])
def test_iqm_equals_scipy_trim_mean(shape):
    scores = np.random.default_rng(sum(shape)).normal(50, 20, size=shape)
    assert interquartile_mean(scores) == pytest.approx(stats.trim_mean(scores.ravel(), 0.25), rel=1e-12)
    assert iqm_interval(scores, n_resamples=200).estimate == pytest.approx(interquartile_mean(scores))


def test_iqm_by_hand():
    # 8 scores: drop the 2 lowest and 2 highest, average the middle four.
    assert interquartile_mean([0, 100, 1, 2, 3, 4, 99, 98]) == pytest.approx((2 + 3 + 4 + 98) / 4)


def test_bootstrap_ci_contains_estimate_is_deterministic_and_shrinks():
    rng = np.random.default_rng(42)
    population = rng.normal(80, 10, size=(200, 2))
    few, many = population[:5], population[:60]
    small = iqm_interval(few, seed=1)
    large = iqm_interval(many, seed=1)
    for est in (small, large):
        assert est.ci_low <= est.estimate <= est.ci_high
        assert est.confidence_level == 0.95
    assert (large.ci_high - large.ci_low) < 0.5 * (small.ci_high - small.ci_low)
    assert iqm_interval(few, seed=1) == small
    assert iqm_interval(few, seed=2) != small
    assert (small.n_seeds, small.n_tasks) == (5, 2)


def test_bootstrap_is_stratified_by_task():
    """Two tasks on very different scales: resampling within tasks keeps the IQM near 50."""
    rng = np.random.default_rng(7)
    scores = np.column_stack([rng.normal(0, 1, 8), rng.normal(100, 1, 8)])
    est = iqm_interval(scores, n_resamples=3000, seed=0)
    # Independent numpy stratified bootstrap with the percentile method.
    boot_rng = np.random.default_rng(123)
    resampled = np.stack(
        [np.concatenate([col[boot_rng.integers(0, 8, 8)] for col in scores.T]) for _ in range(3000)]
    )
    manual = [stats.trim_mean(row, 0.25) for row in resampled]
    manual_low, manual_high = np.percentile(manual, [2.5, 97.5])
    assert est.ci_low == pytest.approx(manual_low, abs=0.15)
    assert est.ci_high == pytest.approx(manual_high, abs=0.15)
    # A pooled (unstratified) bootstrap would mix the tasks and give an interval tens wide.
    assert est.ci_high - est.ci_low < 2.0


def test_interval_edge_cases():
    single = aggregate_interval([3.0])
    assert single.estimate == 3.0 and math.isnan(single.ci_low) and math.isnan(single.ci_high)
    constant = aggregate_interval([2.0, 2.0, 2.0])
    assert (constant.ci_low, constant.estimate, constant.ci_high) == (2.0, 2.0, 2.0)
    assert aggregate_interval([1.0, 2.0, 9.0], aggregate="median").estimate == 2.0
    assert aggregate_interval([1.0, 2.0, 9.0], aggregate="mean").estimate == pytest.approx(4.0)
    bca = aggregate_interval(np.arange(12.0), method="BCa", n_resamples=500)
    assert bca.ci_low <= bca.estimate <= bca.ci_high
    with pytest.raises(ValueError, match="NaN"):
        aggregate_interval([1.0, np.nan])


def test_interval_table(nsr_by_algo):
    table = interval_table(nsr_by_algo, n_resamples=300)
    assert len(table) == 9
    row = table[(table["group"] == "dqn") & (table["aggregate"] == "iqm")].iloc[0]
    assert row["estimate"] == pytest.approx(stats.trim_mean(nsr_by_algo["dqn"], 0.25))
    assert row["ci_low"] <= row["estimate"] <= row["ci_high"]


def test_probability_of_improvement_known_values():
    x = np.random.default_rng(0).normal(size=(6, 3))
    identical = probability_of_improvement(x, x.copy())
    assert identical.estimate == pytest.approx(0.5)
    assert identical.ci_low < 0.5 < identical.ci_high
    separated = probability_of_improvement(x + 100, x)
    assert (separated.estimate, separated.ci_low, separated.ci_high) == (1.0, 1.0, 1.0)
    assert probability_of_improvement(x, x + 100).estimate == 0.0
    assert probability_of_improvement([3.0, 4.0], [1.0, 3.5]).estimate == pytest.approx(0.75)
    assert probability_of_improvement([1.0, 2.0, 3.0], [2.0, 2.0, 2.0]).estimate == pytest.approx(0.5)


def test_probability_of_improvement_equals_mann_whitney_per_task():
    rng = np.random.default_rng(5)
    x = np.round(rng.normal(1.0, 1.0, size=(7, 4)), 1)  # rounding makes ties
    y = np.round(rng.normal(0.0, 1.0, size=(5, 4)), 1)
    expected = np.mean([stats.mannwhitneyu(x[:, k], y[:, k]).statistic / (7 * 5) for k in range(4)])
    est = probability_of_improvement(x, y, n_resamples=500)
    assert est.estimate == pytest.approx(expected, rel=1e-12)
    assert est.ci_low <= est.estimate <= est.ci_high
    flipped = probability_of_improvement(y, x, n_resamples=500)
    assert flipped.estimate == pytest.approx(1.0 - expected, rel=1e-12)
    with pytest.raises(ValueError, match="task counts"):
        probability_of_improvement(x, y[:, :2])


def test_probability_of_improvement_table(nsr_by_algo):
    table = probability_of_improvement_table(nsr_by_algo, n_resamples=300)
    assert len(table) == 6
    pair = table[(table["group_x"] == "improved-reinforce") & (table["group_y"] == "dqn")].iloc[0]
    assert pair["estimate"] == 1.0
    only = probability_of_improvement_table(nsr_by_algo, pairs=[("reinforce", "dqn")], n_resamples=300)
    assert list(only["group_x"]) == ["reinforce"]
