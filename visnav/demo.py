"""The main job (``make run`` = ``visnav demo``): the shipped policy, the planner, a short training, a report.

1. Evaluate the pretrained policy (``visnav.load_agent("pretrained")``) and the classical planner on
   the out-of-distribution test split of the ``sim`` suite (every metric of docs/metrics.md, per-episode JSONL).
2. Train ``improved-reinforce`` briefly with the pretrained recipe (``configs/pretrained.yaml``, a
   shorter budget) to show its learning curve: test-split success against steps and wall-clock.
3. Write ``report.md`` with the comparison table (Markdown + CSV), the learning-curve PNG and an
   episode GIF of the pretrained policy (camera beside the top-down map).

Every stage is skipped when its output exists and its inputs (the shipped weights, the recipe, the job's
sizes, the visnav version) are those it was made from, so an interrupted job resumes where it stopped and a
rerun after an update redoes what the update changed.
"""

from __future__ import annotations

import csv
import hashlib
import json
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from visnav.config import load_yaml

RECIPE = Path(__file__).resolve().parent.parent / "configs" / "pretrained.yaml"
SUMMARY_METRICS = ("nsr", "collision_rate", "timeout_rate", "path_deviation_rate", "cte_rms", "stability",
                   "decision_time_median_ms", "planning_time_median_ms", "spl", "route_completion", "driving_score")


@dataclass(frozen=True)
class MainJob:
    """What the main job does.

    Attributes:
        episodes: test-split instances evaluated per agent (``None``: all 200).
        train_steps: env steps of the short training.
        train_imitation_steps: of those, the planner-labelled warm start.
        curve_every: evaluate the short training every this many steps.
        curve_episodes: test instances per learning-curve point.
        seed: seed of the short training.
        gif_frames: frames of the episode GIF.
    """

    episodes: int | None = None
    train_steps: int = 40_000
    train_imitation_steps: int = 36_000
    curve_every: int = 10_000
    curve_episodes: int = 50
    seed: int = 1
    gif_frames: int = 150


def _records_path(out: Path, stage: str) -> Path:
    """The per-episode records of one evaluation stage."""
    return out / "records" / f"{stage}.jsonl"


def _training_dir(out: Path) -> Path:
    """The run folder of the short training."""
    return out / "short_training"


def _stage_inputs(job: MainJob) -> dict[str, str]:
    """A fingerprint of what each stage's output is made from."""
    import visnav
    from visnav.algos.checkpoint import latest_checkpoint
    from visnav.pretrained import pretrained_checkpoint

    meta = latest_checkpoint(pretrained_checkpoint())
    weights = hashlib.sha256(meta.read_bytes() + meta.with_suffix(".safetensors").read_bytes()).hexdigest()
    recipe = hashlib.sha256(RECIPE.read_bytes()).hexdigest()
    sizes = json.dumps(asdict(job), sort_keys=True)
    return {"pretrained": f"{visnav.__version__} {weights} {job.episodes}",
            "planner": f"{visnav.__version__} {job.episodes}",
            "short_training": f"{visnav.__version__} {recipe} {sizes}"}


def _forget_stale_stages(out: Path, inputs: dict[str, str]) -> None:
    """Removes the outputs of the stages whose inputs differ from those recorded in ``out`` (or are unrecorded)."""
    from visnav.reproduce.stages import atomic_write_text

    path = out / "stage_inputs.json"
    recorded = json.loads(path.read_text()) if path.exists() else {}
    for name, key in inputs.items():
        if recorded.get(name) == key:
            continue
        outputs = [_records_path(out, name)] + ([_training_dir(out)] if name == "short_training" else [])
        stale = [p for p in outputs if p.exists()]
        if stale:
            print(f"[{name}] made from other inputs (weights, recipe, sizes or visnav version): redoing it", flush=True)
        for p in stale:
            shutil.rmtree(p) if p.is_dir() else p.unlink()
    atomic_write_text(path, json.dumps(inputs, indent=2))


def _evaluate(name: str, factory: Any, env_kwargs: dict[str, Any], out: Path, episodes: int | None,
              expert: bool) -> dict[str, float]:
    from visnav.eval.metrics import aggregate_metrics
    from visnav.reproduce.stages import evaluate_to_jsonl, planner_factory

    path = _records_path(out, name)
    print(f"[{name}] evaluating on the sim test split ({episodes or 200} episodes) ...", flush=True)
    traces = evaluate_to_jsonl(path, factory, "sim", "test", episodes=episodes, algo=name, seed=0,
                               expert_factory=planner_factory if expert else None, env_kwargs=env_kwargs,
                               progress=True)
    return aggregate_metrics(traces)


def _train(job: MainJob, out: Path) -> Path:
    from visnav.train import train

    run = _training_dir(out)
    if (run / "result.json").exists():
        return run
    print(f"[training] improved-reinforce, {job.train_steps:,} steps of the pretrained recipe ...", flush=True)
    cfg = dict(load_yaml(RECIPE))
    cfg.update(total_steps=job.train_steps, imitation_steps=job.train_imitation_steps, seed=job.seed,
               eval_every=job.curve_every, eval_episodes=job.curve_episodes, checkpoint_every=job.curve_every,
               progress=True)
    train("improved-reinforce", run, cfg, resume=run.exists())
    return run


def _curve(run: Path) -> dict[str, list[tuple[int, float]]]:
    series: dict[str, list[tuple[int, float]]] = {}
    with (run / "metrics.csv").open() as fh:
        for row in csv.DictReader(fh):
            series.setdefault(row["name"], []).append((int(row["step"]), float(row["value"])))
    return series


def _plot_curve(series: dict[str, list[tuple[int, float]]], path: Path, planner_nsr: float,
                pretrained_nsr: float, curve_episodes: int) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from visnav.reproduce.figures import sliding_average

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    evals = series.get("eval/success_rate", [])
    walls = dict(series.get("eval/train_wall_s", []))
    steps = [s for s, _ in evals]
    nsr = [100 * v for _, v in evals]
    ax1.plot(steps, nsr, "o-", label=f"short training (first {curve_episodes} test scenarios)")
    ax1.axhline(planner_nsr, color="grey", ls="--", label=f"planner {planner_nsr:.1f} %")
    ax1.axhline(pretrained_nsr, color="green", ls=":", label=f"pretrained {pretrained_nsr:.1f} %")
    ax1.set_xlabel("environment steps")
    ax1.set_ylabel("navigation success rate on the test split (%)")
    ax1.set_ylim(0, 100)
    ax1.set_title("Learning curve (greedy evaluation)")
    for s, v in zip(steps, nsr, strict=True):
        if s in walls:
            ax1.annotate(f"{walls[s] / 60:.1f} min", (s, v), textcoords="offset points", xytext=(0, 6), fontsize=8,
                         ha="center")
    ax1.legend(loc="lower right")
    returns = series.get("charts/episodic_return", [])
    if returns:
        x = [s for s, _ in returns]
        y = [v for _, v in returns]
        ax2.plot(x, y, alpha=0.3, label="episode return (training)")
        ax2.plot(x, sliding_average(y, 10), label="sliding average (10)")
    ax2.set_xlabel("environment steps")
    ax2.set_ylabel("episode return")
    ax2.set_title("Training episode returns")
    ax2.legend(loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_main(out: str | Path, job: MainJob | None = None) -> dict[str, Any]:
    """Runs (or resumes) the main job into ``out``; returns the summary (also ``out/summary.json``).

    Raises:
        visnav.algos.checkpoint.CheckpointError: no pretrained checkpoint is installed.
    """
    import torch

    from visnav.eval.tables import write_table
    from visnav.pretrained import pretrained_checkpoint
    from visnav.reproduce.stages import agent_factory, episode_gif, planner_factory

    torch.set_num_threads(1)
    job = job or MainJob()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    pretrained_checkpoint()  # fail early, in one line, when none is installed
    _forget_stale_stages(out, _stage_inputs(job))
    factory, kwargs = agent_factory("pretrained")
    results = {"pretrained": _evaluate("pretrained", factory, dict(kwargs), out, job.episodes, expert=False),
               "planner": _evaluate("planner", planner_factory, {"width": 64, "height": 64}, out, job.episodes,
                                    expert=False)}
    run = _train(job, out)
    short_factory, short_kwargs = agent_factory(run)
    results["short_training"] = _evaluate("short_training", short_factory, dict(short_kwargs), out, job.episodes,
                                          expert=False)
    rows = [{"agent": name, **{m: r.get(m, float("nan")) for m in SUMMARY_METRICS}, "episodes": r["episodes"]}
            for name, r in results.items()]
    write_table(rows, out / "comparison", title="sim suite, test split (out of distribution)")
    curve = _plot_curve(_curve(run), out / "learning_curve.png", results["planner"]["nsr"],
                        results["pretrained"]["nsr"], job.curve_episodes)
    print("[gif] one episode of the pretrained policy ...", flush=True)
    gif = episode_gif(factory, "sim", out / "pretrained_sim.gif", dict(kwargs), job.gif_frames)
    _write_report(out, results, run, curve, gif)
    summary = {"out": str(out.resolve()), "seconds": round(time.perf_counter() - started, 1),
               **{f"{name}_nsr": r["nsr"] for name, r in results.items()}}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _write_report(out: Path, results: dict[str, dict[str, float]], run: Path, curve: Path, gif: Path) -> Path:
    from visnav.pretrained import PRETRAINED_DIR

    table = (out / "comparison.md").read_text()
    series = _curve(run)
    walls = dict(series.get("eval/train_wall_s", []))
    first90 = next((s for s, v in series.get("eval/success_rate", []) if v >= 0.9), None)
    reached = (f"first reached 90 % at step {first90:,} after {walls.get(first90, float('nan')) / 60:.1f} min"
               if first90 is not None else "did not reach 90 % success in this short budget")
    nsr = results["pretrained"]["nsr"]
    versus = f"ours is {92.5 - nsr:.1f} points lower" if nsr < 92.5 else "ours is not lower"
    lines = [
        "# visnav main job",
        "",
        f"The pretrained policy (`{PRETRAINED_DIR.name}/`, see its `MODEL_CARD.md`) drives the 200 out-of-distribution",
        f"test scenarios of the `sim` suite with a navigation success rate of **{nsr:.1f} %** (the paper reports 92.5 %"
        f" in simulation; {versus}).",
        "The classical planner (privileged map, the expert the warm start imitates) is the reference.",
        "",
        table,
        "",
        "Every metric is defined in `docs/metrics.md`; per-episode records are in `records/*.jsonl`.",
        "",
        "## A short training",
        "",
        f"improved-reinforce with the pretrained recipe for {series['eval/success_rate'][-1][0]:,} steps "
        f"({reached}); the full recipe trains for {int(load_yaml(RECIPE)['total_steps']):,} steps.",
        "",
        f"![learning curve]({curve.name})",
        "",
        "## One episode of the pretrained policy",
        "",
        f"![episode]({gif.name})",
        "",
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
