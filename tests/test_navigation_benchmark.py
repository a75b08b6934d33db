"""The seed-level comparison of benchmarks/navigation.py (improved-reinforce against PPO)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

_SPEC = importlib.util.spec_from_file_location("navigation", Path(__file__).parents[1] / "benchmarks" / "navigation.py")
navigation = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(navigation)


def _rows(algo: str, values: list[float]) -> list[dict]:
    return [{"algo": algo, "nsr": v, "first_90_min": float("nan")} for v in values]


def test_compare_reports_anova_tukey_and_improvement_with_the_first_algorithm_ahead():
    ir, ppo = [75.5, 77.0, 80.5], [25.5, 31.0]
    tests = navigation.compare(_rows("improved-reinforce", ir) + _rows("ppo", ppo))
    anova, tukey, poi = tests
    assert anova["p_value"] == pytest.approx(stats.f_oneway(ir, ppo).pvalue, rel=1e-9)
    assert tukey["pair"] == "improved-reinforce − ppo"
    assert tukey["estimate"] == pytest.approx(np.mean(ir) - np.mean(ppo))
    assert 0 < tukey["ci_low"] < tukey["estimate"] < tukey["ci_high"]
    assert poi["estimate"] == 1.0  # every improved-reinforce seed beats every PPO seed


def test_compare_needs_two_algorithms_of_two_seeds_and_summary_has_the_iqm():
    assert navigation.compare(_rows("improved-reinforce", [70.0, 80.0]) + _rows("ppo", [20.0])) == []
    (row,) = navigation.summarise(_rows("ppo", [10.0, 20.0, 30.0, 40.0]))
    assert row["nsr_iqm"] == pytest.approx(25.0) and row["nsr_iqm_boot95_low"] <= 25.0 <= row["nsr_iqm_boot95_high"]
