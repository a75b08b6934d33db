"""Rows of the paper's Tables 2–10, computed from per-episode records (and Table 9's measurements).

Every builder takes :class:`~visnav.eval.records.EpisodeTrace` records (``trace.algo`` = the agent
key, ``trace.seed`` = its training seed, ``trace.suite`` = ``SUITE/GROUP``) and returns a
:class:`pandas.DataFrame`, one row per agent in the given order (agents without records are left
out). Metrics pool all episodes of all seeds of an agent (every seed has the same episodes, so a
rate equals the mean of the per-seed rates); ``nsr_seed_sd`` is the standard deviation of the
per-seed NSR. Paper values sit beside ours in ``paper_*`` columns (from
:mod:`visnav.reproduce.paper_figures`); :func:`paper_comparison` lists where ours differ.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from visnav.eval import statistics as S
from visnav.eval.metrics import aggregate_metrics, discounted_returns, seed_scores
from visnav.eval.records import EpisodeTrace
from visnav.reproduce import paper_figures as P
from visnav.reproduce.presets import MAIN_VARIANTS, OURS, PLANNER, TABLE_VARIANTS, VARIANTS

PLANNER_LABEL = "Classical planner (privileged reference)"

HIGHER_IS_BETTER = {"nsr", "nsr_sim", "nsr_mean", "stability", "accuracy", "macro_recall", "spl", "route_completion",
                    "driving_score"}
"""Metrics where a larger value is better (others compared here are better when smaller)."""

TITLES = {
    "table2": "Table 2: navigation success, path deviation and stability (sim test split)",
    "table3": "Table 3: decision, response and planning times (sim test split)",
    "table4": "Table 4: extreme scenes (heavy rain, thick fog, dense static obstacles, lane changes)",
    "table5": "Table 5: statistics over training seeds (ANOVA + Tukey HSD, IQM, probability of improvement)",
    "table6": "Table 6: ablation (REINFORCE, +ACA, +ResBlock, +attention)",
    "table7": "Table 7: against PPO, SAC and Transformer-DRL (sim test split)",
    "table8": "Table 8: robustness (speed ranges, motion modes, sensor noise)",
    "table9": "Table 9: model resources on this CPU (batch 1, one thread)",
    "table10": "Table 10: urban streets (crossing pedestrians, lane-changing vehicles, cross traffic)",
}


def label(agent: str) -> str:
    """Table row name of an agent key (variant, planner or an extra agent's own label)."""
    if agent in VARIANTS:
        return VARIANTS[agent].label
    return PLANNER_LABEL if agent == PLANNER else agent


def suite_of(trace: EpisodeTrace) -> str:
    """The suite of a record (``sim`` of ``sim/curve``)."""
    return trace.suite.partition("/")[0]


def group_of(trace: EpisodeTrace) -> str:
    """The group of a record (``curve`` of ``sim/curve``; the suite itself when it has no group)."""
    suite, _, group = trace.suite.partition("/")
    return group or suite


def select(traces: Sequence[EpisodeTrace], suite: str | None = None, agent: str | None = None,
           group: str | None = None) -> list[EpisodeTrace]:
    """The records of one suite / agent / group (``None``: any)."""
    return [t for t in traces if (suite is None or suite_of(t) == suite) and (agent is None or t.algo == agent)
            and (group is None or group_of(t) == group)]


def agents_in(traces: Sequence[EpisodeTrace], preferred: Sequence[str]) -> list[str]:
    """``preferred`` agents that have records, then extra agents (neither a variant nor the planner,
    e.g. a pretrained checkpoint) in first-seen order."""
    present = list(dict.fromkeys(t.algo for t in traces))
    extras = [a for a in present if a not in preferred and a not in VARIANTS and a != PLANNER]
    return [a for a in preferred if a in present] + extras


def _seed_sd(traces: Sequence[EpisodeTrace], metric: str) -> float:
    seeds = sorted({t.seed for t in traces})
    if len(seeds) < 2:
        return math.nan
    values = [aggregate_metrics([t for t in traces if t.seed == s])[metric] for s in seeds]
    return float(np.std(values, ddof=1))


def agent_row(agent: str, traces: Sequence[EpisodeTrace], metrics: Sequence[str]) -> dict[str, Any]:
    """``algorithm, agent, seeds, episodes`` and the pooled ``metrics`` of one agent's records."""
    m = aggregate_metrics(traces)
    row: dict[str, Any] = {"algorithm": label(agent), "agent": agent, "seeds": len({t.seed for t in traces}),
                           "episodes": int(m["episodes"])}
    for key in metrics:
        row[key] = _seed_sd(traces, "nsr") if key == "nsr_seed_sd" else m[key]
    return row


def _with_paper(row: dict[str, Any], paper: Mapping[str, float], names: Mapping[str, str]) -> dict[str, Any]:
    for ours, theirs in names.items():
        row[f"paper_{ours}"] = paper.get(theirs, math.nan)
    return row


def _rows(traces: Sequence[EpisodeTrace], suite: str, agents: Sequence[str], metrics: Sequence[str],
          paper: Mapping[str, Mapping[str, float]], names: Mapping[str, str],
          extra: Callable[[str, list[EpisodeTrace], dict[str, Any]], None] | None = None) -> pd.DataFrame:
    records = select(traces, suite)
    rows = []
    for agent in agents_in(records, agents):
        mine = select(records, agent=agent)
        row = agent_row(agent, mine, metrics)
        if extra is not None:
            extra(agent, mine, row)
        rows.append(_with_paper(row, paper.get(agent, {}), names))
    return pd.DataFrame(rows)


def _preferred(table: str) -> list[str]:
    return [*TABLE_VARIANTS.get(table, TABLE_VARIANTS["table2"]), PLANNER]


def table2(traces: Sequence[EpisodeTrace], agents: Sequence[str] | None = None) -> pd.DataFrame:
    """NSR, path deviation, stability, fault recovery (and SPL, route completion, driving score) on ``sim``."""
    paper = {k: {**v, "fault_recovery_time_s": P.FAULT_RECOVERY_S if k == OURS else math.nan}
             for k, v in P.TABLE2.items()}
    return _rows(traces, "sim", agents or _preferred("table2"),
                 ["nsr", "nsr_seed_sd", "collision_rate", "timeout_rate", "path_deviation_rate", "stability",
                  "fault_recovery_time_s", "spl", "route_completion", "driving_score"],
                 paper, {"nsr": "nsr_sim", "nsr_real": "nsr_real", "path_deviation_rate": "path_deviation_rate",
                         "stability": "stability", "fault_recovery_time_s": "fault_recovery_time_s"})


def table3(traces: Sequence[EpisodeTrace], agents: Sequence[str] | None = None) -> pd.DataFrame:
    """Decision latency (ms, wall clock), response time (s, simulated), planning time (ms) on ``sim``."""
    return _rows(traces, "sim", agents or _preferred("table2"),
                 ["decision_time_median_ms", "decision_time_p95_ms", "response_time_s", "response_events",
                  "response_events_unanswered", "planning_time_median_ms", "planning_time_p95_ms"],
                 P.TABLE3, {"decision_sim_s": "decision_sim_s", "decision_real_s": "decision_real_s",
                            "response_s": "response_s", "planning_s": "planning_s"})


def _group_nsr(groups: Sequence[str]) -> Callable[[str, list[EpisodeTrace], dict[str, Any]], None]:
    def add(agent: str, mine: list[EpisodeTrace], row: dict[str, Any]) -> None:
        for g in groups:
            members = select(mine, group=g)
            row[f"nsr_{g}"] = aggregate_metrics(members)["nsr"] if members else math.nan
    return add


def _groups(traces: Sequence[EpisodeTrace], suite: str) -> list[str]:
    return list(dict.fromkeys(group_of(t) for t in select(traces, suite)))


def table4(traces: Sequence[EpisodeTrace], agents: Sequence[str] | None = None) -> pd.DataFrame:
    """NSR per extreme scene (and overall), collision rate, fault recovery time on ``extreme``."""
    groups = _groups(traces, "extreme")
    paper = {k: {**v, "fault_recovery_time_s": P.FAULT_RECOVERY_S} for k, v in P.TABLE4.items()}
    return _rows(traces, "extreme", agents or _preferred("table2"),
                 ["nsr", "nsr_seed_sd", "collision_rate", "path_deviation_rate", "fault_recovery_time_s"],
                 paper, {**{f"nsr_{g}": g for g in groups}, "fault_recovery_time_s": "fault_recovery_time_s"},
                 _group_nsr(groups))


def table6(traces: Sequence[EpisodeTrace], agents: Sequence[str] | None = None) -> pd.DataFrame:
    """Ablation on ``sim``: NSR, accuracy, recall, deviation, stability and the NSR gain over "+ACA"."""
    frame = _rows(traces, "sim", agents or TABLE_VARIANTS["table6"],
                  ["nsr", "nsr_seed_sd", "accuracy", "macro_recall", "path_deviation_rate", "stability"],
                  {k: {"nsr": v} for k, v in P.TABLE6_NSR.items()}, {"nsr": "nsr"})
    frame = frame[frame["agent"] != PLANNER].reset_index(drop=True) if len(frame) else frame
    if len(frame) and "ir_aca" in set(frame["agent"]):
        base = float(frame.loc[frame["agent"] == "ir_aca", "nsr"].iloc[0])
        frame["nsr_gain_over_aca"] = frame["nsr"] - base
        frame["paper_nsr_gain_over_aca"] = frame["paper_nsr"] - P.TABLE6_NSR["ir_aca"]
    return frame


def table7(traces: Sequence[EpisodeTrace], agents: Sequence[str] | None = None) -> pd.DataFrame:
    """PPO, SAC, Transformer-DRL and ours on ``sim``: NSR, decision latency, accuracy, recall, deviation."""
    frame = _rows(traces, "sim", agents or TABLE_VARIANTS["table7"],
                  ["nsr", "nsr_seed_sd", "decision_time_median_ms", "accuracy", "macro_recall",
                   "path_deviation_rate", "stability"],
                  P.TABLE7, {"nsr": "nsr_sim", "nsr_real": "nsr_real", "decision_sim_s": "decision_sim_s",
                             "accuracy": "accuracy", "macro_recall": "macro_recall",
                             "path_deviation_rate": "path_deviation_rate", "stability": "stability"})
    return frame[frame["agent"] != PLANNER].reset_index(drop=True) if len(frame) else frame


def table8(traces: Sequence[EpisodeTrace], agents: Sequence[str] | None = None) -> pd.DataFrame:
    """NSR per robustness scene, their mean, decision latency (median and spread over scenes), deviation."""
    groups = _groups(traces, "robustness")

    def add(agent: str, mine: list[EpisodeTrace], row: dict[str, Any]) -> None:
        _group_nsr(groups)(agent, mine, row)
        per_group = [row[f"nsr_{g}"] for g in groups]
        row["nsr_mean"] = float(np.nanmean(per_group)) if per_group else math.nan
        lat = [aggregate_metrics(select(mine, group=g))["decision_time_median_ms"] for g in groups]
        lat = [v for v in lat if math.isfinite(v)]
        row["latency_spread_ms"] = float(max(lat) - min(lat)) if lat else math.nan

    return _rows(traces, "robustness", agents or _preferred("table8"),
                 ["nsr", "nsr_seed_sd", "decision_time_median_ms", "path_deviation_rate"],
                 P.TABLE8, {"nsr_mean": "nsr_mean", "decision_time_median_ms": "latency_ms",
                            "latency_spread_ms": "latency_spread_ms", "path_deviation_rate": "path_deviation_rate",
                            "memory_mb": "memory_mb", "compute_load": "compute_load"}, add)


def table10(traces: Sequence[EpisodeTrace], agents: Sequence[str] | None = None) -> pd.DataFrame:
    """Urban streets: NSR, collisions, driving score, latency, response and recovery times."""
    return _rows(traces, "urban", agents or [*MAIN_VARIANTS, PLANNER],
                 ["nsr", "nsr_seed_sd", "collision_rate", "collisions_per_km", "driving_score", "route_completion",
                  "decision_time_median_ms", "response_time_s", "fault_recovery_time_s"], {}, {})


STAT_METRICS = ("nsr", "path_deviation_rate", "stability", "accuracy")
"""Table 5's metrics (the paper's core indicators)."""


def table5(traces: Sequence[EpisodeTrace], agents: Sequence[str] | None = None, ours: str = OURS,
           metrics: Sequence[str] = STAT_METRICS, suite: str = "sim", n_resamples: int = 2000) -> pd.DataFrame:
    """Statistics over training seeds on ``suite``: one-way ANOVA, Tukey HSD against ours, IQM with a
    95 % stratified-bootstrap CI (strata: the suite's groups) and the probability that ours is better.

    Only agents with at least two seeds take part; a metric that is undefined for some (agent, seed,
    group) cell (e.g. accuracy without expert labels) is left out. For lower-is-better metrics the
    probability of improvement compares negated scores, so it always reads "ours is better".

    Returns:
        Tidy rows: ``metric, analysis (anova | tukey | iqm | p_improvement), group_x, group_y,
        estimate, ci_low, ci_high, statistic, df_between, df_within, p_value, significant, seeds``.
    """
    records = select(traces, suite)
    preferred = list(agents or MAIN_VARIANTS)
    names = [a for a in agents_in(records, preferred)
             if a in preferred and a != PLANNER and len({t.seed for t in select(records, agent=a)}) >= 2]
    rows: list[dict[str, Any]] = []
    if len(names) < 2:
        return pd.DataFrame(rows, columns=_T5_COLUMNS)
    records = [t for t in records if t.algo in names]
    for metric in metrics:
        flat = {a: v[:, 0] for a, v in seed_scores(records, metric, "algo", None).items()}
        strata = seed_scores(records, metric, "algo", "suite")
        if not all(np.all(np.isfinite(v)) for v in (*flat.values(), *strata.values())):
            continue
        sign = 1.0 if metric in HIGHER_IS_BETTER else -1.0
        base = {"metric": metric, "higher_is_better": metric in HIGHER_IS_BETTER}
        anova = S.one_way_anova(flat)
        rows.append({**base, "analysis": "anova", "group_x": "all", "group_y": "", "statistic": anova.f_statistic,
                     "df_between": anova.df_between, "df_within": anova.df_within, "p_value": anova.p_value,
                     "estimate": anova.eta_squared, "significant": bool(anova.p_value < P.TABLE5_ALPHA)
                     if math.isfinite(anova.p_value) else None, "seeds": anova.n_observations})
        if ours in flat:
            tukey = S.tukey_hsd(flat, alpha=P.TABLE5_ALPHA)
            for rec in tukey.to_dict("records"):
                if ours not in (rec["group1"], rec["group2"]):
                    continue
                other = rec["group2"] if rec["group1"] == ours else rec["group1"]
                flip = 1.0 if rec["group1"] == other else -1.0  # estimate = ours − other
                low, high = sorted((flip * rec["ci_low"], flip * rec["ci_high"]))
                rows.append({**base, "analysis": "tukey", "group_x": label(ours), "group_y": label(other),
                             "estimate": flip * rec["mean_diff"], "ci_low": low, "ci_high": high,
                             "p_value": rec["p_adj"], "significant": bool(rec["reject"])})
        for agent in names:
            est = S.iqm_interval(strata[agent], n_resamples=n_resamples)
            rows.append({**base, "analysis": "iqm", "group_x": label(agent), "estimate": est.estimate,
                         "ci_low": est.ci_low, "ci_high": est.ci_high, "seeds": est.n_seeds})
        if ours in strata:
            for agent in names:
                if agent == ours:
                    continue
                est = S.probability_of_improvement(sign * strata[ours], sign * strata[agent], n_resamples=n_resamples)
                rows.append({**base, "analysis": "p_improvement", "group_x": label(ours), "group_y": label(agent),
                             "estimate": est.estimate, "ci_low": est.ci_low, "ci_high": est.ci_high,
                             "seeds": est.n_seeds})
    return pd.DataFrame(rows, columns=_T5_COLUMNS)


_T5_COLUMNS = ["metric", "higher_is_better", "analysis", "group_x", "group_y", "estimate", "ci_low", "ci_high",
               "statistic", "df_between", "df_within", "p_value", "significant", "seeds"]


def value_accuracy(traces: Sequence[EpisodeTrace], tolerance: float = 0.1, gamma: float = 0.99) -> float:
    """Share of steps whose critic value is within ``tolerance`` × the return range of the realised return.

    The value-function "accuracy" of Fig 11(a), in our reading: ``G_t`` and the range (max G − min G
    over the pooled steps with a finite value) as for ``value_mae`` in docs/metrics.md; NaN without
    critic values or with a zero range.
    """
    values, returns = [], []
    for t in traces:
        v = np.asarray(t.value, dtype=np.float64)
        g = discounted_returns(np.asarray(t.reward, dtype=np.float64), gamma)
        keep = np.isfinite(v)
        values.append(v[keep])
        returns.append(g[keep])
    v, g = (np.concatenate(values), np.concatenate(returns)) if values else (np.empty(0), np.empty(0))
    if v.size == 0 or np.ptp(g) == 0:
        return math.nan
    return float(np.mean(np.abs(v - g) <= tolerance * np.ptp(g)))


def table9(resources: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    """Table 9 rows from the resource measurements (one dict per model, see ``stages.resources_stage``)."""
    columns = ["algorithm", "agent", "encoder", "resolution", "params", "flops_m", "weight_mb", "act_median_ms",
               "act_p95_ms", "ort_median_ms", "ort_p95_ms", "ort_peak_rss_mb", "torch_peak_rss_mb"]
    rows = [{c: r.get(c, math.nan) for c in columns} for r in resources]
    return pd.DataFrame(rows, columns=columns)


def table9_paper() -> pd.DataFrame:
    """The paper's Jetson figures for Table 9 (claims, ranges over its three boards)."""
    rows = []
    for key, value in P.TABLE9_CLAIMS.items():
        low, high = value if isinstance(value, tuple) else (value, value)
        rows.append({"claim": key, "low": float(low), "high": float(high), "platforms": ", ".join(P.TABLE9_PLATFORMS)})
    return pd.DataFrame(rows)


TABLE_DIGITS = {"params": 0, "seeds": 0, "df_between": 0, "df_within": 0, "estimate": 3, "ci_low": 3, "ci_high": 3,
                "statistic": 3, "p_value": 4}
"""Decimals of the reproduction's tables beyond :data:`visnav.eval.tables.COLUMN_DIGITS`."""


def paper_comparison(tables: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """Every (table, algorithm, metric) with both our value and the paper's: the difference and whether
    ours is lower/higher and better/worse.

    A ``paper_X`` column is compared with our column ``X`` when both exist and are finite.
    """
    rows = []
    for name, frame in tables.items():
        if frame is None or not len(frame) or "algorithm" not in frame:
            continue
        for column in frame.columns:
            if not column.startswith("paper_") or column[len("paper_"):] not in frame.columns:
                continue
            metric = column[len("paper_"):]
            for rec in frame.to_dict("records"):
                ours, theirs = rec[metric], rec[column]
                if not (_finite(ours) and _finite(theirs)):
                    continue
                diff = float(ours) - float(theirs)
                higher = _base_metric(metric) in HIGHER_IS_BETTER
                better = diff > 0 if higher else diff < 0
                rows.append({"table": name, "algorithm": rec["algorithm"], "metric": metric, "ours": float(ours),
                             "paper": float(theirs), "difference": diff,
                             "ours_is": "lower" if diff < 0 else "higher" if diff > 0 else "equal",
                             "verdict": "equal" if diff == 0 else "better" if better else "worse"})
    return pd.DataFrame(rows, columns=["table", "algorithm", "metric", "ours", "paper", "difference", "ours_is",
                                       "verdict"])


def _base_metric(metric: str) -> str:
    return "nsr" if metric.startswith("nsr") else metric


def _finite(value: Any) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


BUILDERS: dict[str, Callable[[Sequence[EpisodeTrace]], pd.DataFrame]] = {
    "table2": table2, "table3": table3, "table4": table4, "table5": table5, "table6": table6, "table7": table7,
    "table8": table8, "table10": table10,
}
"""Record-based table builders (Table 9 is built from measurements)."""
