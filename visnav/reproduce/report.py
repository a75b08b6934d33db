"""``report.md``: the run's tables inline, its figures and GIFs linked, and ours beside the paper's."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from visnav.reproduce import paper_figures as P
from visnav.reproduce.presets import VARIANTS, Preset
from visnav.reproduce.resources import machine
from visnav.reproduce.tables import TITLES
from visnav.sim.suite import SUITE_NAMES
from visnav.util import atomic_write_text, versions

FIGURE_CAPTIONS = {
    "fig8": "Fig 8 — decision accuracy and macro recall against the planner's labels over training",
    "fig9": "Fig 9 — success rate of the checkpoints and cumulative training time",
    "fig10": "Fig 10 — critic RMSE and MAE (normalised by the return range) over training",
    "fig11": "Fig 11 — value-function accuracy and policy accuracy over training",
    "fig12": "Fig 12 — episode rewards with a sliding average (training; held-out test episodes)",
}

UNITS = {"nsr": "points", "stability": "points", "accuracy": "points", "macro_recall": "points",
         "path_deviation_rate": "points", "fault_recovery_time_s": "s", "decision_time_median_ms": "ms",
         "latency_spread_ms": "ms"}


def _fmt(value: Any, digits: int = 2) -> str:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return str(value)
    return "–" if math.isnan(number) else f"{number:.{digits}f}"


def beside_the_paper(tables: Mapping[str, pd.DataFrame]) -> list[str]:
    """Markdown lines: per table, where ours are lower (or worse) than the paper's and by how much."""
    comparison = tables.get("comparison", pd.DataFrame())
    lines: list[str] = []
    for name in (f"table{k}" for k in range(2, 11)):
        title = TITLES[name].split(":")[0]
        part = comparison[comparison["table"] == name] if len(comparison) else comparison
        notes = _notes(name, tables)
        if not len(part) and not notes:
            continue
        lines.append(f"**{title}.**")
        for rec in part.to_dict("records") if len(part) else []:
            unit = UNITS.get(rec["metric"], "points" if rec["metric"].startswith("nsr") else "")
            if rec["ours_is"] == "equal":
                lines.append(f"- {rec['algorithm']}, `{rec['metric']}`: ours {_fmt(rec['ours'])} equals the paper's.")
                continue
            worse = " (worse)" if rec["verdict"] == "worse" else " (better)"
            lines.append(f"- {rec['algorithm']}, `{rec['metric']}`: ours {_fmt(rec['ours'])} vs paper "
                         f"{_fmt(rec['paper'])}: ours are **{rec['ours_is']}** by {_fmt(abs(rec['difference']))} "
                         f"{unit}{worse}.")
        lines += [f"- {n}" for n in notes]
        lines.append("")
    return lines


def _notes(name: str, tables: Mapping[str, pd.DataFrame]) -> list[str]:
    notes = {
        "table2": ["The paper's real-robot NSR (`paper_nsr_real`) has no counterpart here: everything here is "
                   "the embedded simulator."],
        "table3": ["Not comparable: the paper's decision time is 0.85 s per decision for ours; ours is the "
                   "wall-clock latency of one decision in milliseconds on this CPU, and the paper's response and "
                   "planning times have no stated definition (see docs/metrics.md §9)."],
        "table5": [f"The paper states {P.TABLE5_CLAIM}; it gives no F or p values to compare. Ours are in the "
                   "table (seeds are the unit)."],
        "table7": [f"The paper states ours {P.TABLE7_NSR_MARGIN[0]}–{P.TABLE7_NSR_MARGIN[1]} NSR points above PPO, "
                   "SAC and Transformer-DRL, without per-algorithm values."],
        "table8": ["The paper's Table 8 runs on a Jetson Xavier NX (latency 18.9 ms, 48.5 MB, 43.2 % load); our "
                   "latency is this CPU's, one thread."],
        "table9": ["The paper's figures are Jetson measurements (see `table9_paper`); ours are this CPU's and are "
                   "not compared number by number."],
        "table10": [f"The paper gives no numbers for Table 10 ({P.TABLE10_CLAIM})."],
    }.get(name, [])
    if name == "table5":
        frame = tables.get("table5", pd.DataFrame())
        anova = frame[frame["analysis"] == "anova"] if len(frame) else frame
        for rec in anova.to_dict("records") if len(anova) else []:
            verdict = "significant" if rec["significant"] else "not significant"
            notes.append(f"ANOVA on `{rec['metric']}`: F = {_fmt(rec['statistic'])}, p = {_fmt(rec['p_value'], 4)} "
                         f"({verdict} at {P.TABLE5_ALPHA}).")
    return notes


def write_report(out: str | Path, preset: Preset, tables: Mapping[str, pd.DataFrame],
                 resources: Mapping[str, Any] | None, seconds: Mapping[str, float]) -> Path:
    """Writes ``out/report.md`` (atomically) from the tables and figures already in ``out``."""
    out = Path(out)
    mach = (resources or {}).get("machine") or machine()
    ver = versions()
    lines = [
        f"# visnav reproduce — preset `{preset.name}`",
        "",
        f"{preset.description}. Machine: {mach['cpu']}, {mach['cores']} cores; date {mach['date']}; "
        f"Python {ver['python']}, torch {ver['torch']}, gymnasium {ver['gymnasium']}, "
        f"stable-baselines3 {ver['stable_baselines3']}, visnav {ver['visnav']} (commit {ver['git_commit'] or '?'}).",
        "",
        "Our numbers come from visnav's embedded simulator (out-of-distribution **test** split); the paper's "
        "(Hu 2026, PLoS One 21(5): e0347775) from CARLA Town05 and a real robot. `paper_*` columns cite the paper "
        "(values it states in its text; some derived from stated differences, see "
        "`visnav/reproduce/paper_figures.py`). Metric definitions: docs/metrics.md.",
        "",
        "## Setup",
        "",
        f"- Seeds: {', '.join(map(str, preset.seeds))}; training env `{preset.env_id}` "
        f"({', '.join(f'{k}={v}' for k, v in preset.env_kwargs.items())}).",
        "- Trainings (env steps): " + ", ".join(f"{VARIANTS[v].label} {preset.steps[v]:,}" for v in preset.variants)
        + ".",
        "- Evaluation: first " + ", ".join(
            f"{'all' if preset.episodes_per_group.get(s) is None else preset.episodes_per_group[s]} per group of "
            f"`{s}`" for s in SUITE_NAMES) + f" ({preset.split} split); expert labels on "
        + ", ".join(f"`{s}`" for s in preset.expert_suites) + "."
        + (f" Episodes capped at {preset.max_episode_steps} decisions (a capped episode counts as a timeout)."
           if preset.max_episode_steps else ""),
        f"- Stage times (s): {', '.join(f'{k} {v:.0f}' for k, v in seconds.items())}.",
    ]
    if preset.name == "smoke":
        lines += ["", "> **Smoke preset:** policies are trained for a few hundred steps and episodes are capped; "
                  "the numbers check the pipeline and say nothing about the methods."]
    lines += ["", "## Tables", ""]
    for name in tables:
        md = out / "tables" / f"{name}.md"
        if md.exists():
            lines += [md.read_text(encoding="utf-8").strip(), "",
                      f"Files: [{name}.csv](tables/{name}.csv), [{name}.md](tables/{name}.md)", ""]
    lines += ["## Figures", ""]
    for name, caption in FIGURE_CAPTIONS.items():
        lines += [f"![{caption}](figures/{name}.png)", "", f"*{caption}* — [figures/{name}.png](figures/{name}.png)",
                  ""]
    lines += ["## Episodes", "", "Ours (first seed) on the first test instance of each suite, camera view beside "
              "the top-down map:", ""]
    lines += [f"- `{s}`: [gifs/{s}.gif](gifs/{s}.gif)" for s in SUITE_NAMES]
    lines += ["", "## Beside the paper", "",
              "Where a paper value exists for one of our numbers; NSR, stability, accuracy and recall are better "
              "when higher, deviation and recovery times when lower.", ""]
    lines += beside_the_paper(tables)
    return atomic_write_text(out / "report.md", "\n".join(lines).rstrip() + "\n")
