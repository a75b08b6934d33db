"""Navigation quality of trained runs on the suite's test split : improved-reinforce vs PPO.

For every run folder it evaluates the final checkpoint on the 200 out-of-distribution test scenarios
of the ``sim`` suite (``visnav.eval.runner``, every metric of docs/metrics.md, JSONL records), reads the
training-time evaluations (``eval/success_rate`` on the same 200 scenarios, ``eval/train_wall_s``:
training wall-clock without evaluations) and writes:

* ``navigation_runs.md`` / ``.csv``: one row per run (the docs/metrics.md metrics, training wall-clock, the
  step and wall-clock of the first evaluation at ≥ 90 % success);
* ``navigation_summary.md`` / ``.csv``: per algorithm, seeds as the unit (mean NSR with a
  t-interval and the stratified-bootstrap interval of :mod:`visnav.eval.statistics`, the IQM with
  its interval);
* ``navigation_tests.md`` / ``.csv`` (two or more algorithms of at least two seeds each): the
  statistical tests on the seeds' NSR — one-way ANOVA, Tukey HSD for every pair and the probability of
  improvement with its bootstrap interval;
* ``navigation_curves.png``: test-split success against training wall-clock;
* ``records/<run>.jsonl``.

Usage::

    python benchmarks/navigation.py --runs runs/nav_ir_s1 runs/nav_ir_s2 runs/nav_ir_s3 runs/nav_ppo_s1 \
        --out docs/results
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from visnav.eval.metrics import aggregate_metrics
from visnav.eval.records import read_jsonl
from visnav.eval.statistics import aggregate_interval, one_way_anova, probability_of_improvement, tukey_hsd
from visnav.eval.tables import write_table
from visnav.reproduce.stages import agent_factory, evaluate_to_jsonl

METRICS = ("nsr", "collision_rate", "timeout_rate", "path_deviation_rate", "stability", "spl", "route_completion",
           "driving_score", "decision_time_median_ms")


def curve(run: Path) -> list[tuple[int, float, float]]:
    """``(step, success %, training wall-clock s)`` of a run's evaluations."""
    rows: dict[int, dict[str, float]] = {}
    with (run / "metrics.csv").open() as fh:
        for r in csv.DictReader(fh):
            if r["name"] in ("eval/success_rate", "eval/train_wall_s"):
                rows.setdefault(int(r["step"]), {})[r["name"]] = float(r["value"])
    # eval/success_rate is in % (runs trained before visnav logged it in % hold fractions: train them again)
    return [(s, v["eval/success_rate"], v.get("eval/train_wall_s", float("nan")))
            for s, v in sorted(rows.items()) if "eval/success_rate" in v]


def first_reach(points: list[tuple[int, float, float]], level: float = 90.0) -> tuple[int | None, float]:
    """Step and training wall-clock (s) of the first evaluation at or above ``level`` % (None, NaN if never)."""
    for step, success, wall in points:
        if success >= level:
            return step, wall
    return None, float("nan")


def evaluate_run(run: Path, out: Path) -> dict[str, Any]:
    """Evaluates a run's final checkpoint on the sim test split; one table row."""
    config = json.loads((run / "result.json").read_text()) if (run / "result.json").exists() else {}
    factory, kwargs = agent_factory(run)
    meta = factory(None).meta  # the factory ignores the env: one loaded agent
    algo, seed = meta.get("algo", "agent"), int(meta["config"]["seed"])
    path = out / "records" / f"{run.name}.jsonl"
    evaluate_to_jsonl(path, factory, "sim", "test", algo=algo, train_seed=seed, seed=0,
                      env_kwargs=dict(kwargs), progress=True)
    metrics = aggregate_metrics(read_jsonl(path))
    points = curve(run)
    step90, wall90 = first_reach(points)
    return {"run": run.name, "algo": algo, "seed": seed, "steps": config.get("step", points[-1][0] if points else 0),
            **{m: metrics[m] for m in METRICS}, "episodes": int(metrics["episodes"]),
            "train_wall_min": points[-1][2] / 60 if points else float("nan"),
            "first_90_step": step90, "first_90_min": wall90 / 60}


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per-algorithm mean NSR over seeds with a 95 % t-interval and a stratified-bootstrap interval."""
    out = []
    for algo in sorted({r["algo"] for r in rows}):
        nsr = np.array([r["nsr"] for r in rows if r["algo"] == algo])
        n = len(nsr)
        half = stats.t.ppf(0.975, n - 1) * nsr.std(ddof=1) / np.sqrt(n) if n > 1 else float("nan")
        boot = aggregate_interval(nsr[:, None], aggregate="mean")
        iqm = aggregate_interval(nsr[:, None], aggregate="iqm")
        reached = [r["first_90_min"] for r in rows if r["algo"] == algo]
        out.append({"algo": algo, "seeds": n, "nsr_mean": float(nsr.mean()), "nsr_t95_low": nsr.mean() - half,
                    "nsr_t95_high": nsr.mean() + half, "nsr_boot95_low": boot.ci_low, "nsr_boot95_high": boot.ci_high,
                    "nsr_min": float(nsr.min()), "nsr_max": float(nsr.max()),
                    "nsr_iqm": iqm.estimate, "nsr_iqm_boot95_low": iqm.ci_low, "nsr_iqm_boot95_high": iqm.ci_high,
                    "seeds_reaching_90": int(sum(np.isfinite(reached))),
                    "first_90_min_mean": float(np.nanmean(reached)) if np.isfinite(reached).any() else float("nan")})
    return out


def compare(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Statistical tests between algorithms on the seeds' NSR: one row for the ANOVA, one per pair (Tukey HSD and
    the probability that the first algorithm of the pair beats the second); empty with fewer than two
    algorithms of at least two seeds."""
    groups = {a: np.array([r["nsr"] for r in rows if r["algo"] == a]) for a in sorted({r["algo"] for r in rows})}
    groups = {a: v for a, v in groups.items() if len(v) >= 2}
    if len(groups) < 2:
        return []
    anova = one_way_anova(groups)
    out = [{"test": "one-way ANOVA", "pair": " / ".join(groups), "statistic": anova.f_statistic,
            "p_value": anova.p_value, "estimate": anova.eta_squared, "ci_low": float("nan"), "ci_high": float("nan"),
            "note": f"F({anova.df_between}, {anova.df_within}); estimate = eta squared"}]
    for pair in tukey_hsd(groups).to_dict("records"):  # mean_diff = mean2 − mean1: reported as mean1 − mean2
        first, second = pair["group1"], pair["group2"]
        poi = probability_of_improvement(groups[first], groups[second])
        out.append({"test": "Tukey HSD", "pair": f"{first} − {second}", "statistic": float("nan"),
                    "p_value": pair["p_adj"], "estimate": -pair["mean_diff"], "ci_low": -pair["ci_high"],
                    "ci_high": -pair["ci_low"], "note": "NSR points, family-wise 95 % interval"})
        out.append({"test": "probability of improvement", "pair": f"P({first} > {second})",
                    "statistic": float("nan"), "p_value": float("nan"), "estimate": poi.estimate,
                    "ci_low": poi.ci_low, "ci_high": poi.ci_high, "note": "stratified bootstrap, 95 %"})
    return out


def plot(runs: list[Path], path: Path) -> Path:
    """Test-split success of every run against its training wall-clock."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for run in runs:
        points = curve(run)
        if points:
            ax.plot([p[2] / 60 for p in points], [p[1] for p in points], "o-", label=run.name)
    ax.axhline(90, color="grey", ls=":", label="90 %")
    ax.axhline(92.5, color="black", ls="--", lw=0.8, label="paper 92.5 %")
    ax.set_xlabel("training wall-clock, evaluations excluded (min, 2-core machine)")
    ax.set_ylabel("success on the 200 test scenarios (%)")
    ax.set_ylim(0, 100)
    ax.set_title("sim suite, out-of-distribution test split")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", nargs="+", required=True, help="run folders of visnav train")
    parser.add_argument("--out", default="docs/results", help="output folder")
    args = parser.parse_args()
    out = Path(args.out)
    runs = [Path(r) for r in args.runs]
    rows = [evaluate_run(run, out) for run in runs]
    write_table(rows, out / "navigation_runs", title="Final checkpoints, sim suite test split (200 scenarios)")
    write_table(summarise(rows), out / "navigation_summary", title="Per algorithm, seeds as the unit")
    tests = compare(rows)
    if tests:
        write_table(tests, out / "navigation_tests", title="Tests between algorithms on the seeds' NSR")
    plot(runs, out / "navigation_curves.png")
    print((out / "navigation_runs.md").read_text())
    print((out / "navigation_summary.md").read_text())
    if tests:
        print((out / "navigation_tests.md").read_text())


if __name__ == "__main__":
    main()
