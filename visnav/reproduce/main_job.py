"""The main job (``make run`` = ``visnav demo`` = ``visnav reproduce --preset main``) as stages of the one pipeline.

1. ``evaluate/pretrained``, ``evaluate/planner``: the shipped policy (``visnav.load_agent("pretrained")``)
   and the classical planner on the out-of-distribution test split of the ``sim`` suite
   (per-episode records in ``records/AGENT.jsonl``).
2. ``train/short_training``, ``evaluate/short_training``: improved-reinforce with the pretrained
   recipe on a shorter budget, evaluated greedily on the test split during training (its learning
   curve) and afterwards like the other two.
3. ``tables/comparison`` (``comparison.md`` + ``.csv``), ``figures/learning_curve`` (PNG),
   ``gifs/pretrained_sim`` (one episode of the pretrained policy, camera beside the top-down map) and
   ``report`` (``report.md`` and ``summary.json``, the test-split success rate of each agent).

A stage is redone when what it is made from changes (the shipped weights, the recipe, the job's
sizes, the visnav version), by the rule of :mod:`visnav.reproduce.pipeline`.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

from visnav.config import load_yaml
from visnav.eval.metrics import aggregate_metrics
from visnav.eval.records import read_jsonl
from visnav.eval.tables import write_table
from visnav.pretrained import PRETRAINED_DIR, PRETRAINED_NAME, recipe_path
from visnav.reproduce import stages as S
from visnav.reproduce.figures import main_learning_curve
from visnav.reproduce.pipeline import Stage
from visnav.reproduce.presets import MainJob
from visnav.util import atomic_write_text

AGENTS = ("pretrained", "planner", "short_training")
"""The rows of the comparison table, in order."""
SUMMARY_METRICS = ("nsr", "collision_rate", "timeout_rate", "path_deviation_rate", "cte_rms", "stability",
                   "decision_time_median_ms", "planning_time_median_ms", "spl", "route_completion", "driving_score")
"""The columns of the comparison table (defined in docs/metrics.md)."""
PAPER_SIM_NSR = 92.5
"""The paper's navigation success rate in simulation, which the report sets ours beside."""
TRAINING = "short_training"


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
                     needs=needs)

    return [
        evaluation("pretrained"),
        evaluation("planner"),
        Stage(f"train/{TRAINING}",
              lambda: S.train_variant("improved-reinforce", run, {**config, "progress": progress}),
              outputs=(run / "result.json",), inputs={"algo": "improved-reinforce", "config": config},
              workspace=(run,)),
        evaluation(TRAINING),
        Stage("tables/comparison", lambda: write_comparison(out),
              outputs=(out / "comparison.md", out / "comparison.csv"),
              needs=tuple(f"evaluate/{a}" for a in AGENTS)),
        Stage("figures/learning_curve", lambda: plot_learning_curve(out, job.curve_episodes),
              outputs=(out / "learning_curve.png",), inputs={"curve_episodes": job.curve_episodes},
              needs=(f"train/{TRAINING}", "evaluate/pretrained", "evaluate/planner")),
        Stage("gifs/pretrained_sim",
              lambda: S.episode_gif(pretrained[0], "sim", out / "pretrained_sim.gif", pretrained[1], job.gif_frames),
              outputs=(out / "pretrained_sim.gif",), inputs={"checkpoint": weights, "frames": job.gif_frames}),
        Stage("report", lambda: write_report(out), outputs=(out / "report.md", out / "summary.json"),
              inputs={"recipe_total_steps": int(load_yaml(recipe_path())["total_steps"])},
              needs=("tables/comparison", "figures/learning_curve", "gifs/pretrained_sim", f"train/{TRAINING}")),
    ]


def results(out: Path) -> dict[str, dict[str, float]]:
    """The aggregate metrics of every agent's records."""
    return {agent: aggregate_metrics(read_jsonl(records_path(out, agent))) for agent in AGENTS}


def write_comparison(out: Path) -> Path:
    """``comparison.md`` + ``.csv``: one row per agent, the :data:`SUMMARY_METRICS` and the episode count."""
    rows = [{"agent": name, **{m: r.get(m, float("nan")) for m in SUMMARY_METRICS}, "episodes": r["episodes"]}
            for name, r in results(out).items()]
    return write_table(rows, out / "comparison", title="sim suite, test split (out of distribution)")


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


def write_report(out: Path) -> Path:
    """``report.md`` (the comparison table, the learning curve, the GIF) and ``summary.json``
    (``{AGENT_nsr: test-split success rate in %}``)."""
    metrics = results(out)
    nsr_of = {agent: r["nsr"] for agent, r in metrics.items()}
    table = (out / "comparison.md").read_text()
    series = training_series(out / TRAINING)
    walls = dict(series.get("eval/train_wall_s", []))
    first90 = next((s for s, v in series.get("eval/success_rate", []) if v >= 0.9), None)
    reached = (f"first reached 90 % at step {first90:,} after {walls.get(first90, float('nan')) / 60:.1f} min"
               if first90 is not None else "did not reach 90 % success in this short budget")
    nsr = nsr_of["pretrained"]
    versus = f"ours is {PAPER_SIM_NSR - nsr:.1f} points lower" if nsr < PAPER_SIM_NSR else "ours is not lower"
    trained = series["eval/success_rate"][-1][0] if series.get("eval/success_rate") else 0
    lines = [
        "# visnav main job",
        "",
        f"The pretrained policy (`{PRETRAINED_DIR.name}/`, see its `MODEL_CARD.md`) drives the "
        f"{int(metrics['pretrained']['episodes'])} out-of-distribution",
        f"test scenarios of the `sim` suite with a navigation success rate of **{nsr:.1f} %** (the paper reports "
        f"{PAPER_SIM_NSR} % in simulation; {versus}).",
        "The classical planner (it plans on the privileged map; the warm start learns from its labels) is the "
        "reference.",
        "",
        table,
        "",
        "Every metric is defined in `docs/metrics.md`; per-episode records are in `records/*.jsonl`.",
        "",
        "## A short training",
        "",
        f"improved-reinforce with the pretrained recipe for {trained:,} steps ({reached}); the full recipe trains "
        f"for {int(load_yaml(recipe_path())['total_steps']):,} steps.",
        "",
        "![learning curve](learning_curve.png)",
        "",
        "## One episode of the pretrained policy",
        "",
        "![episode](pretrained_sim.gif)",
        "",
    ]
    atomic_write_text(out / "summary.json", json.dumps({f"{a}_nsr": v for a, v in nsr_of.items()}, indent=2))
    return atomic_write_text(out / "report.md", "\n".join(lines))
