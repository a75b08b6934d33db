"""The main job (``make run`` = ``visnav demo`` = ``visnav reproduce --preset main``) as stages of the one pipeline.

1. ``evaluate/pretrained``, ``evaluate/planner``: the shipped policy (``visnav.load_agent("pretrained")``)
   and the classical planner on the out-of-distribution test split of the ``sim`` suite
   (per-episode records in ``records/AGENT.jsonl``).
2. ``train/short_training``, ``evaluate/short_training``: improved-reinforce with the pretrained
   recipe on a shorter budget, evaluated greedily on the test split during training (its learning
   curve) and afterwards like the other two.
3. ``tables/comparison`` (``comparison.md`` + ``.csv``: every metric with its unit and a 95 % interval),
   ``figures/learning_curve`` (PNG), ``gifs/pretrained_sim`` (one evaluated episode of the pretrained
   policy that shows the task, camera beside the top-down map, captioned) and ``report`` (``report.md``
   and ``summary.json``, the test-split success rate of each agent in %).

Each stage logs its result as soon as it finishes (and a rerun logs the stored result of a stage it skips).

A stage is redone when what it is made from changes (the shipped weights, the recipe, the job's
sizes, the visnav version), by the rule of :mod:`visnav.reproduce.pipeline`.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from visnav.config import load_yaml
from visnav.eval.intervals import episode_bootstrap
from visnav.eval.metrics import aggregate_metrics
from visnav.eval.records import read_jsonl
from visnav.eval.runner import EVAL_SEED, scenario_seeds
from visnav.eval.tables import MARKDOWN_MISSING, to_csv
from visnav.pretrained import PRETRAINED_DIR, PRETRAINED_NAME, recipe_path
from visnav.reproduce import stages as S
from visnav.reproduce.figures import main_learning_curve
from visnav.reproduce.gif import captioned_gif, outcome, showcase
from visnav.reproduce.pipeline import Stage
from visnav.reproduce.presets import MainJob
from visnav.sim.suite import get_suite
from visnav.util import atomic_write_text

AGENTS = ("pretrained", "planner", "short_training")
"""The rows of the comparison table, in order."""
SUMMARY_METRICS = ("nsr", "collision_rate", "timeout_rate", "path_deviation_rate", "cte_rms", "stability",
                   "decision_time_median_ms", "planning_time_median_ms", "spl", "route_completion", "driving_score")
"""The columns of the comparison table (defined in docs/metrics.md)."""
PAPER_SIM_NSR = 92.5
"""The paper's navigation success rate in simulation, which the report sets ours beside."""
TRAINING = "short_training"
GIF_EPISODE = "gif_episode.json"
"""Which episode the GIF shows (scenario id, index in the test split, reset seed, outcome, steps)."""


def records_path(out: Path, agent: str) -> Path:
    """The per-episode records of one agent."""
    return out / "records" / f"{agent}.jsonl"


def train_config(job: MainJob) -> dict[str, Any]:
    """The short training's config: the pretrained recipe with the job's budget, seed and evaluation cadence."""
    cfg = dict(load_yaml(recipe_path()))
    cfg.update(total_steps=job.train_steps, imitation_steps=job.train_imitation_steps, seed=job.seed,
               eval_every=job.curve_every, eval_episodes=job.curve_episodes, checkpoint_every=job.curve_every)
    return cfg


def plan(job: MainJob, out: str | Path, progress: bool = True) -> list[Stage]:
    """The stages of the main job in run order, writing into ``out``.

    Args:
        job: its sizes.
        out: its folder.
        progress: progress bars of the training and the evaluations.

    Raises:
        visnav.algos.checkpoint.CheckpointError: no pretrained checkpoint is installed.
    """
    out = Path(out)
    weights = S.checkpoint_digest(PRETRAINED_NAME)
    run = out / TRAINING
    config = train_config(job)
    pretrained = S.agent_factory(PRETRAINED_NAME)
    short = S.agent_factory(run)
    evaluations = {"pretrained": (*pretrained, {"checkpoint": weights}, ()),
                   "planner": (S.planner_factory, job.planner_env_kwargs, {"env_kwargs": job.planner_env_kwargs}, ()),
                   TRAINING: (*short, {}, (f"train/{TRAINING}",))}

    def evaluation(agent: str) -> Stage:
        factory, kwargs, inputs, needs = evaluations[agent]
        path = records_path(out, agent)

        def run_it() -> None:
            S.evaluate_to_jsonl(path, factory, "sim", "test", episodes=job.episodes, algo=agent,
                                env_kwargs=dict(kwargs), progress=progress)

        return Stage(f"evaluate/{agent}", run_it, outputs=(path,), inputs={**inputs, "episodes": job.episodes},
                     needs=needs, summary=lambda: success_line(path))

    return [
        evaluation("pretrained"),
        evaluation("planner"),
        Stage(f"train/{TRAINING}",
              lambda: S.train_variant("improved-reinforce", run, {**config, "progress": progress}),
              outputs=(run / "result.json",), inputs={"algo": "improved-reinforce", "config": config},
              workspace=(run,), summary=lambda: training_line(run, job.curve_episodes)),
        evaluation(TRAINING),
        Stage("tables/comparison", lambda: write_comparison(out),
              outputs=(out / "comparison.md", out / "comparison.csv"),
              needs=tuple(f"evaluate/{a}" for a in AGENTS)),
        Stage("figures/learning_curve", lambda: plot_learning_curve(out, job.curve_episodes),
              outputs=(out / "learning_curve.png",), inputs={"curve_episodes": job.curve_episodes},
              needs=(f"train/{TRAINING}", "evaluate/pretrained", "evaluate/planner")),
        Stage("gifs/pretrained_sim", lambda: write_gif(out, pretrained[0], pretrained[1], job.gif_frames),
              outputs=(out / "pretrained_sim.gif", out / GIF_EPISODE),
              inputs={"checkpoint": weights, "frames": job.gif_frames},
              needs=("evaluate/pretrained",), summary=lambda: gif_line(out)),
        Stage("report", lambda: write_report(out), outputs=(out / "report.md", out / "summary.json"),
              inputs={"recipe_total_steps": int(load_yaml(recipe_path())["total_steps"])},
              needs=("tables/comparison", "figures/learning_curve", "gifs/pretrained_sim", f"train/{TRAINING}"),
              summary=lambda: str((out / "report.md").resolve())),
    ]


def success_line(records: Path) -> str:
    """An evaluation's result in one line: its success rate and episode count."""
    traces = read_jsonl(records)
    return f"NSR {aggregate_metrics(traces)['nsr']:.1f} % of {len(traces)} test scenarios"


def training_line(run: Path, curve_episodes: int) -> str:
    """A training's result in one line: its steps and its last greedy success rate."""
    result = json.loads((run / "result.json").read_text())
    return (f"{result['step']:,} steps, greedy success {result['eval']['success_rate']:.1f} % on the first "
            f"{curve_episodes} test scenarios")


def gif_line(out: Path) -> str:
    """The GIF's episode in one line."""
    shown = json.loads((out / GIF_EPISODE).read_text())
    return f"{shown['scenario_id']}, {shown['outcome']} in {shown['steps']} steps"


def write_gif(out: Path, factory: Any, env_kwargs: Mapping[str, Any], frames: int) -> Path:
    """``pretrained_sim.gif``: the pretrained policy's episode of :func:`visnav.reproduce.gif.showcase` among its
    evaluated test scenarios (replayed with the evaluation's reset seed, so it is the recorded episode),
    captioned; ``gif_episode.json`` says which it is and how it ended."""
    traces = read_jsonl(records_path(out, "pretrained"))
    chosen = traces[showcase(traces)]
    index = [si.id for si in get_suite("sim", "test")].index(chosen.scenario_id)
    seed = scenario_seeds("sim", "test", [index], EVAL_SEED)[0]
    path = out / "pretrained_sim.gif"
    trace = captioned_gif(factory, "sim", path, "test", index, seed, dict(env_kwargs), frames)
    atomic_write_text(out / GIF_EPISODE, json.dumps({"scenario_id": trace.scenario_id, "index": index,
                                                      "seed": seed, "outcome": outcome(trace),
                                                      "steps": trace.n_steps}))
    return path


def results(out: Path) -> dict[str, dict[str, float]]:
    """The aggregate metrics of every agent's records."""
    return {agent: aggregate_metrics(read_jsonl(records_path(out, agent))) for agent in AGENTS}


UNITS = {"nsr": "% of episodes", "collision_rate": "% of episodes", "timeout_rate": "% of episodes",
         "path_deviation_rate": "% of steps", "cte_rms": "m", "stability": "% of steps",
         "decision_time_median_ms": "ms", "planning_time_median_ms": "ms", "spl": "%", "route_completion": "%",
         "driving_score": "%"}
"""The unit of every :data:`SUMMARY_METRICS` column (all rates are percentages, see docs/metrics.md)."""
CONFIDENCE = 0.95
"""Coverage of the comparison table's intervals (percentile bootstrap over the episodes)."""


def write_comparison(out: Path) -> Path:
    """``comparison.md`` + ``.csv``: every :data:`SUMMARY_METRICS` value of every agent with its unit and a
    95 % interval (:func:`visnav.eval.intervals.episode_bootstrap`, the episodes resampled).

    The Markdown has one row per metric (value and interval per agent); the CSV one row per agent with
    ``METRIC``, ``METRIC_low`` and ``METRIC_high`` columns and the episode count.
    """
    traces = {agent: read_jsonl(records_path(out, agent)) for agent in AGENTS}
    values = {agent: aggregate_metrics(t) for agent, t in traces.items()}
    spans = {agent: episode_bootstrap(t, SUMMARY_METRICS, confidence=CONFIDENCE) for agent, t in traces.items()}
    rows = []
    for agent in AGENTS:
        row: dict[str, Any] = {"agent": agent}
        for m in SUMMARY_METRICS:
            row.update({m: values[agent][m], f"{m}_low": spans[agent][m][0], f"{m}_high": spans[agent][m][1]})
        rows.append({**row, "episodes": int(values[agent]["episodes"])})
    csv_path = out / "comparison.csv"
    atomic_write_text(csv_path, to_csv(rows))

    def cell(agent: str, metric: str) -> str:
        value, (low, high) = values[agent][metric], spans[agent][metric]
        if value != value:
            return MARKDOWN_MISSING
        digits = 2 if UNITS[metric] in ("m", "ms") else 1
        span = f" ({low:.{digits}f}–{high:.{digits}f})" if low == low else ""
        return f"{value:.{digits}f}{span}"

    counts = ", ".join(f"{a} {int(values[a]['episodes'])}" for a in AGENTS)
    lines = [f"### sim suite, test split (out of distribution); episodes: {counts}", "",
             f"Each cell: the value and, in parentheses, its {100 * CONFIDENCE:.0f} % interval (percentile bootstrap "
             "over the episodes).", "",
             "| metric | unit | " + " | ".join(AGENTS) + " |", "| :--- | :--- |" + " ---: |" * len(AGENTS)]
    lines += [f"| {m} | {UNITS[m]} | " + " | ".join(cell(a, m) for a in AGENTS) + " |" for m in SUMMARY_METRICS]
    atomic_write_text(out / "comparison.md", "\n".join(lines) + "\n")
    return csv_path


def training_series(run: Path) -> dict[str, list[tuple[int, float]]]:
    """Every metric of a run's ``metrics.csv`` as ``{name: [(step, value), ...]}``."""
    series: dict[str, list[tuple[int, float]]] = {}
    with (run / "metrics.csv").open() as fh:
        for row in csv.DictReader(fh):
            series.setdefault(row["name"], []).append((int(row["step"]), float(row["value"])))
    return series


def plot_learning_curve(out: Path, curve_episodes: int) -> Path:
    """``learning_curve.png``: the short training's test-split success against steps, the planner and the
    pretrained policy as reference lines, beside its training episode returns."""
    series = training_series(out / TRAINING)
    references = {agent: aggregate_metrics(read_jsonl(records_path(out, agent)))["nsr"]
                  for agent in ("planner", "pretrained")}
    return main_learning_curve(series.get("eval/success_rate", []), dict(series.get("eval/train_wall_s", [])),
                               series.get("charts/episodic_return", []), references, curve_episodes,
                               out / "learning_curve.png")


def deviates(metrics: Mapping[str, Mapping[str, float]]) -> bool:
    """Whether the planner leaves the reference path more often than the pretrained policy (a newcomer asks why)."""
    return metrics["planner"]["path_deviation_rate"] > metrics["pretrained"]["path_deviation_rate"]


def deviation_note() -> str:
    """Why the planner's ``path_deviation_rate`` is higher than the policy's although it collides less."""
    return ("The planner leaves the reference path more often (`path_deviation_rate`: steps with |cross-track "
            "error| > 0.5 m) although it collides less: it drives the cheapest collision-free path to the goal, "
            "whose cost grows only with the square of the distance to the reference path (0.25 per metre at "
            "0.5 m), so it cuts bends and keeps 1.1 m from obstacles (docs/planner.md), while the policy was "
            "trained on a reward that pays for |cross-track error| <= 0.2 m and charges every step beyond 0.5 m "
            "(docs/simulator.md). The metric measures lane keeping, not safety.")


def write_report(out: Path) -> Path:
    """``report.md`` (the comparison table with units and intervals, the learning curve, the GIF) and
    ``summary.json`` (``{AGENT_nsr: test-split success rate in %}``)."""
    metrics = results(out)
    nsr_of = {agent: r["nsr"] for agent, r in metrics.items()}
    table = (out / "comparison.md").read_text()
    series = training_series(out / TRAINING)
    walls = dict(series.get("eval/train_wall_s", []))
    first90 = next((s for s, v in series.get("eval/success_rate", []) if v >= 90.0), None)
    reached = (f"first reached 90 % at step {first90:,} after {walls.get(first90, float('nan')) / 60:.1f} min"
               if first90 is not None else "did not reach 90 % success in this short budget")
    nsr = nsr_of["pretrained"]
    versus = f"ours is {PAPER_SIM_NSR - nsr:.1f} points lower" if nsr < PAPER_SIM_NSR else "ours is not lower"
    trained = series["eval/success_rate"][-1][0] if series.get("eval/success_rate") else 0
    shown = json.loads((out / GIF_EPISODE).read_text())
    lines = [
        "# visnav main job",
        "",
        "The pretrained policy (shipped inside the visnav package: `visnav/assets/pretrained/`, here "
        f"`{PRETRAINED_DIR}`; `visnav evaluate --pretrained` runs it; model card `MODEL_CARD.md` in that folder) "
        f"drives the {int(metrics['pretrained']['episodes'])} out-of-distribution",
        f"test scenarios of the `sim` suite with a navigation success rate of **{nsr:.1f} %** (the paper reports "
        f"{PAPER_SIM_NSR} % in simulation; {versus}).",
        "The classical planner (it plans on the privileged map; the warm start learns from its labels) is the "
        "reference.",
        "",
        table,
        "",
        "Every rate is a percentage (NSR 81.0 means 81.0 % of the episodes), as in `visnav evaluate`, "
        "`summary.json` and a training's `eval/success_rate`. Intervals come from resampling the episodes, so "
        "they show how much a figure would move on another draw of such scenarios (one policy, one seed); "
        "latencies are this machine's wall clock. Every metric is defined in `docs/metrics.md`; per-episode "
        "records are in `records/*.jsonl`.",
        "",
        *([deviation_note(), ""] if deviates(metrics) else []),
        "## A short training",
        "",
        f"improved-reinforce with the pretrained recipe for {trained:,} steps ({reached}); the full recipe trains "
        f"for {int(load_yaml(recipe_path())['total_steps']):,} steps.",
        "",
        "![learning curve](learning_curve.png)",
        "",
        "## One episode of the pretrained policy",
        "",
        f"Scenario `{shown['scenario_id']}` ({shown['outcome']} in {shown['steps']} decisions): a test episode "
        "chosen to show the task (a success among obstacles, in daylight where the records have one; "
        "`visnav.reproduce.gif.showcase`). Camera view beside the top-down map; the caption gives the step, "
        "the action chosen and the outcome.",
        "",
        "![episode](pretrained_sim.gif)",
        "",
    ]
    atomic_write_text(out / "summary.json", json.dumps({f"{a}_nsr": v for a, v in nsr_of.items()}, indent=2))
    return atomic_write_text(out / "report.md", "\n".join(lines))
