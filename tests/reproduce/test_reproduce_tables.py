"""Table builders of the reproduction on hand-made traces (no simulator)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.eval.conftest import build_trace
from visnav.reproduce import paper_figures as P
from visnav.reproduce import tables as T
from visnav.reproduce.figures import sliding_average
from visnav.reproduce.presets import OURS, PLANNER


def episodes(agent: str, seed: int, suite: str, successes: list[bool], cte: float = 0.0):
    """One trace per entry of ``successes`` (a failure is a collision)."""
    out = []
    for i, ok in enumerate(successes):
        out.append(build_trace(n_steps=10, algo=agent, seed=seed, suite=suite, success=ok, collision=not ok,
                               collision_kind=None if ok else "static", cte=np.full(10, cte),
                               scenario_id=f"{suite}-{i}"))
    return out


@pytest.fixture
def sim_traces():
    traces = []
    # ours: seed 0 4/4, seed 1 3/4 -> 87.5 %; REINFORCE: 1/4 and 2/4 -> 37.5 %, with deviation
    traces += episodes(OURS, 0, "sim/straight", [True, True]) + episodes(OURS, 0, "sim/curve", [True, True])
    traces += episodes(OURS, 1, "sim/straight", [True, False]) + episodes(OURS, 1, "sim/curve", [True, True])
    traces += episodes("reinforce", 0, "sim/straight", [True, False], 0.8)
    traces += episodes("reinforce", 0, "sim/curve", [False, False], 0.8)
    traces += episodes("reinforce", 1, "sim/straight", [True, True], 0.8)
    traces += episodes("reinforce", 1, "sim/curve", [False, False], 0.8)
    traces += episodes(PLANNER, 0, "sim/straight", [True, True]) + episodes(PLANNER, 0, "sim/curve", [True, True])
    return traces


def test_table2_pools_seeds_and_cites_the_paper(sim_traces):
    frame = T.table2(sim_traces)
    assert list(frame["agent"]) == [OURS, "reinforce", PLANNER]
    ours = frame.iloc[0]
    assert ours["algorithm"] == "Improved REINFORCE (ours)" and ours["seeds"] == 2 and ours["episodes"] == 8
    assert ours["nsr"] == pytest.approx(87.5)
    assert ours["nsr_seed_sd"] == pytest.approx(np.std([100.0, 75.0], ddof=1))
    assert ours["paper_nsr"] == P.TABLE2[OURS]["nsr_sim"] and ours["paper_nsr_real"] == 92.3
    assert frame.iloc[1]["nsr"] == pytest.approx(37.5)
    assert frame.iloc[1]["path_deviation_rate"] == pytest.approx(100.0)
    assert math.isnan(frame.iloc[2]["paper_nsr"])  # the planner has no paper value


def test_table4_and_table8_split_nsr_by_group():
    traces = episodes(OURS, 0, "extreme/heavy_rain", [True, False]) + episodes(OURS, 0, "extreme/thick_fog", [True])
    frame = T.table4(traces)
    assert frame.loc[0, "nsr_heavy_rain"] == pytest.approx(50.0) and frame.loc[0, "nsr_thick_fog"] == 100.0
    assert frame.loc[0, "paper_nsr_heavy_rain"] == 88.2 and frame.loc[0, "nsr"] == pytest.approx(100 * 2 / 3)
    robust = episodes(OURS, 0, "robustness/a", [True, False]) + episodes(OURS, 0, "robustness/b", [True])
    frame8 = T.table8(robust)
    # the mean over scenes (as the paper averages), not the pooled rate
    assert frame8.loc[0, "nsr_mean"] == pytest.approx(75.0) and frame8.loc[0, "nsr"] == pytest.approx(100 * 2 / 3)


def test_table6_gain_over_aca():
    traces = (episodes("ir_aca", 0, "sim/straight", [True, False, False, False])
              + episodes(OURS, 0, "sim/straight", [True, True, True, False]))
    frame = T.table6(traces)
    assert list(frame["agent"]) == ["ir_aca", OURS]
    assert frame.set_index("agent").loc[OURS, "nsr_gain_over_aca"] == pytest.approx(50.0)
    assert frame.set_index("agent").loc[OURS, "paper_nsr_gain_over_aca"] == pytest.approx(4.2)


def test_table5_statistics_over_seeds(sim_traces):
    frame = T.table5(sim_traces, n_resamples=200)
    assert set(frame["metric"]) == {"nsr", "path_deviation_rate", "stability"}  # accuracy: no expert labels
    nsr = frame[frame["metric"] == "nsr"].set_index("analysis")
    assert nsr.loc["anova", "df_between"] == 1 and nsr.loc["anova", "df_within"] == 2
    assert nsr.loc["tukey", "estimate"] == pytest.approx(87.5 - 37.5)  # ours − other
    # per task: straight ties (100/50 vs 50/100 -> 0.5), curve separates (100/100 vs 0/0 -> 1); mean 0.75
    assert nsr.loc["p_improvement", "estimate"] == pytest.approx(0.75)
    dev = frame[(frame["metric"] == "path_deviation_rate") & (frame["analysis"] == "p_improvement")]
    assert dev["estimate"].iloc[0] == pytest.approx(1.0)  # lower deviation is better: ours wins
    assert PLANNER not in set(frame["group_x"]) | set(frame["group_y"])


def test_table5_needs_two_seeds():
    traces = episodes(OURS, 0, "sim/straight", [True]) + episodes("reinforce", 0, "sim/straight", [False])
    assert T.table5(traces).empty


def test_paper_comparison_states_lower_and_worse(sim_traces):
    comparison = T.paper_comparison({"table2": T.table2(sim_traces)})
    row = comparison[(comparison["algorithm"] == "REINFORCE") & (comparison["metric"] == "nsr")].iloc[0]
    assert row["ours_is"] == "lower" and row["verdict"] == "worse"
    assert row["difference"] == pytest.approx(37.5 - 90.1)
    dev = comparison[(comparison["algorithm"] == "Improved REINFORCE (ours)")
                     & (comparison["metric"] == "path_deviation_rate")].iloc[0]
    assert dev["ours_is"] == "lower" and dev["verdict"] == "better"


def test_value_accuracy():
    rewards = np.array([1.0, 0.0, 2.0, 0.0])
    from visnav.eval.metrics import discounted_returns

    g = discounted_returns(rewards)
    exact = build_trace(reward=rewards, value=g)
    assert T.value_accuracy([exact]) == 1.0
    off = build_trace(reward=rewards, value=g + np.array([0.0, 10.0, 0.0, 10.0]))
    assert T.value_accuracy([off]) == 0.5
    assert math.isnan(T.value_accuracy([build_trace(reward=rewards)]))  # no critic


def test_sliding_average():
    np.testing.assert_allclose(sliding_average([1, 2, 3, 4], 2), [1, 1.5, 2.5, 3.5])
    assert sliding_average([], 3).size == 0


def test_training_time_integrates_sps_and_ignores_a_resume_pause(tmp_path):
    from visnav.reproduce.stages import training_frame, training_time

    run = tmp_path / "runs" / OURS / "seed0"
    run.mkdir(parents=True)
    # 100 steps/s for 1000 steps, 50 steps/s for the next 1000; the run stops, resumes an hour later
    # from its step-1000 checkpoint, logs step 2000 again (now at 100 steps/s) and goes on.
    rows = [(1000, 0.0, 100.0), (2000, 20.0, 50.0), (2000, 3630.0, 100.0), (3000, 3640.0, 200.0)]
    lines = ["step,wall_time,name,value"] + [f"{s},{t},charts/SPS,{v}" for s, t, v in rows]
    (run / "metrics.csv").write_text("\n".join(lines) + "\n")
    frame = training_frame(tmp_path, "charts/SPS")
    assert list(frame["step"]) == [1000, 2000, 3000]  # the re-logged step replaces the first one
    times = training_time(frame)
    np.testing.assert_allclose(times["value"], [10.0, 20.0, 25.0])
    assert times["wall_s"].max() > 3600  # row timestamps would have counted the pause
