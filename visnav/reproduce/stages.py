"""The building blocks of the reproduction's stages, each callable on its own with explicit arguments.

Trainings (:func:`train_variant`), agents (:func:`agent_factory`, :func:`planner_factory`),
evaluations into JSONL records (:func:`evaluate_suite` through :func:`evaluate_to_jsonl`, around the
one evaluation loop :func:`visnav.eval.runner.evaluate`), learning curves (:func:`learning_curve`),
Table 9 measurements (:func:`measure_resources`), episode GIFs (:func:`episode_gif`), tables
(:func:`build_tables`, :func:`write_tables`) and figures (:func:`write_figures`). Each writes its
outputs atomically (a temporary file renamed into place, or a training run's ``result.json`` written
last), so a file that exists is complete. Which of them run, and when they are redone, is decided by
the stage runner :mod:`visnav.reproduce.pipeline`; the jobs that compose them are
:mod:`visnav.reproduce.paper` and :mod:`visnav.reproduce.main_job`.

Run-directory layout of the paper's presets (``out/``)::

    runs/VARIANT/seedS/            visnav train run folders (config, metrics.csv, checkpoints, result.json)
    records/SUITE/GROUP/AGENT__sS.jsonl   per-episode EpisodeTrace records of one agent and seed
    curves/VARIANT/seedS/step_N/GROUP.jsonl   learning-curve records of the checkpoint at step N
    resources.json                 Table 9 measurements and the machine
    tables/tableK.{csv,md}         Tables 2–10 (and table9_paper, comparison)
    figures/figK.png               Figs 8–12
    gifs/SUITE.gif                 one episode of ours per suite, camera beside the map
    report.md
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from visnav.agents import load_agent
from visnav.algos.checkpoint import latest_checkpoint, list_checkpoints
from visnav.eval.metrics import aggregate_metrics
from visnav.eval.records import EpisodeTrace, read_jsonl
from visnav.eval.runner import AgentFactory, evaluate
from visnav.eval.tables import write_table
from visnav.planner import BatchPlannerAgent
from visnav.pretrained import resolve
from visnav.reproduce import figures as F
from visnav.reproduce import tables as T
from visnav.reproduce.gif import captioned_gif
from visnav.reproduce.presets import OURS
from visnav.reproduce.resources import machine, measure_agent
from visnav.sim.suite import suite_groups
from visnav.train import train
from visnav.util import atomic_write_text

# --------------------------------------------------------------------------- training


def run_dir(out: Path, variant: str, seed: int) -> Path:
    """The run folder of one training."""
    return Path(out) / "runs" / variant / f"seed{seed}"


def train_variant(algo: str, folder: str | Path, config: Mapping[str, Any]) -> Path:
    """Trains (or resumes) one run into ``folder``; skipped when ``folder/result.json`` exists.

    Args:
        algo: ``visnav train`` algorithm.
        folder: run folder.
        config: the full config (``total_steps``, ``seed``, ``env_id``, ...).

    Returns:
        The run folder.
    """
    folder = Path(folder)
    if not (folder / "result.json").exists():
        train(algo, folder, config=dict(config), resume=True)
    return folder


# --------------------------------------------------------------------------- agents


def agent_factory(checkpoint: str | Path) -> tuple[AgentFactory, dict[str, Any]]:
    """An agent factory for :func:`evaluate_suite` from a checkpoint, and the env kwargs it needs.

    The agent is :func:`visnav.load_agent`'s (its ``value`` is already in the env's reward units,
    NaN for ``reinforce``). The checkpoint is loaded on the first call (so a skipped evaluation
    loads nothing).
    """
    holder: dict[str, Any] = {}

    def get() -> Any:
        if "agent" not in holder:
            holder["agent"] = load_agent(checkpoint)
        return holder["agent"]

    return (lambda env: get()), _LazyKwargs(get)


class _LazyKwargs(Mapping):
    """The agent's env kwargs, loading the agent only when they are read."""

    def __init__(self, get: Callable[[], Any]) -> None:
        self._get = get

    def __getitem__(self, key: str) -> Any:
        return self._get().env_kwargs[key]

    def __iter__(self):
        return iter(self._get().env_kwargs)

    def __len__(self) -> int:
        return len(self._get().env_kwargs)


def planner_factory(env: Any) -> Any:
    """The classical planner as a batched agent of the vector env ``env`` (it reports each decision's compute time,
    ``planning_times_s``)."""
    return BatchPlannerAgent(env)


# --------------------------------------------------------------------------- evaluation


def checkpoint_digest(checkpoint: str | Path) -> str:
    """sha256 of the newest checkpoint (sidecar + tensors) that :func:`visnav.load_agent` would load from
    ``checkpoint`` (a run folder, a ``checkpoints/`` folder, a checkpoint file or ``"pretrained"``).

    Raises:
        visnav.algos.checkpoint.CheckpointError: no checkpoint there (``"pretrained"`` on an install without one).
        FileNotFoundError: ``checkpoint`` is a folder without checkpoints.
    """
    path = resolve(checkpoint)
    if path.is_dir() and (path / "checkpoints").is_dir():
        path = path / "checkpoints"
    meta = latest_checkpoint(path) if path.is_dir() else path.with_suffix(".json")
    if meta is None:
        raise FileNotFoundError(f"no checkpoint in {path}")
    return hashlib.sha256(meta.read_bytes() + meta.with_suffix(".safetensors").read_bytes()).hexdigest()


def atomic_write_jsonl(path: str | Path, traces: Sequence[EpisodeTrace]) -> Path:
    """Writes ``traces`` to ``path``, one JSON object per line, all or nothing."""
    return atomic_write_text(path, "".join(t.to_json() + "\n" for t in traces))


def evaluate_to_jsonl(path: str | Path, agent_factory: AgentFactory, suite: str, split: str = "test",
                      **kwargs: Any) -> list[EpisodeTrace]:
    """:func:`visnav.eval.runner.evaluate` into the JSONL file ``path``; when ``path`` exists, its records instead.

    The file is written once the whole evaluation is done (atomically), so an interrupted stage
    leaves no file and is redone on resume.

    Args:
        path: the JSONL file.
        agent_factory: ``env -> agent``.
        suite: ``SUITE`` or ``SUITE/GROUP``.
        split: ``test`` or ``train``.
        **kwargs: the other arguments of :func:`visnav.eval.runner.evaluate` (``episodes``, ``seed``,
            ``algo``, ``train_seed``, ``expert_factory``, ``env_kwargs``, ``max_steps``, ``progress``).

    Returns:
        The records, in suite order.
    """
    path = Path(path)
    if path.exists():
        return read_jsonl(path)
    kwargs.setdefault("progress", False)
    traces = evaluate(agent_factory, suite, split, **kwargs)
    atomic_write_jsonl(path, traces)
    return traces


def records_path(out: Path, suite: str, group: str, agent: str, seed: int) -> Path:
    """The JSONL file of one (suite group, agent, seed) evaluation."""
    return Path(out) / "records" / suite / group / f"{agent}__s{seed}.jsonl"


def evaluate_suite(factory: AgentFactory, agent: str, seed: int, suite: str, out: str | Path,
                   episodes_per_group: int | None, split: str = "test", env_kwargs: Mapping[str, Any] | None = None,
                   expert: bool = False, max_steps: int | None = None, progress: bool = False) -> list[EpisodeTrace]:
    """Evaluates one agent on every group of ``suite`` into ``out/records/SUITE/GROUP/AGENT__sSEED.jsonl``.

    Args:
        factory: agent factory (:func:`agent_factory`, :func:`planner_factory`, or any ``env -> agent``).
        agent: the agent's key (``trace.algo``).
        seed: its training seed (``trace.seed``).
        suite: ``sim``, ``extreme``, ``robustness`` or ``urban``.
        out: run directory.
        episodes_per_group: the first this many instances of each group (``None``: all).
        split: ``test`` or ``train``.
        env_kwargs: env options (the policy's camera resolution).
        expert: label every step with the planner's action.
        max_steps: cap on decisions per episode.
        progress: per-episode progress bar.

    Returns:
        The records of every group (read back when the files exist).
    """
    traces: list[EpisodeTrace] = []
    for group in suite_groups(suite):
        path = records_path(Path(out), suite, group.name, agent, seed)
        traces += evaluate_to_jsonl(path, factory, f"{suite}/{group.name}", split=split, episodes=episodes_per_group,
                                    algo=agent, train_seed=seed,
                                    expert_factory=planner_factory if expert else None,
                                    env_kwargs=dict(env_kwargs or {}), max_steps=max_steps, progress=progress)
    return traces


def load_records(out: str | Path) -> list[EpisodeTrace]:
    """Every evaluation record under ``out/records`` (sorted paths, so the order is stable)."""
    return [t for p in sorted((Path(out) / "records").rglob("*.jsonl")) for t in read_jsonl(p)]


# --------------------------------------------------------------------------- learning curves

_STEP = re.compile(r"step_(\d+)\.json$")


def learning_curve(run: str | Path, out: str | Path, episodes_per_group: int, split: str = "test",
                   max_steps: int | None = None) -> list[dict[str, Any]]:
    """Evaluates every checkpoint of a run on the first instances of each ``sim`` group, with expert labels.

    Records go to ``out/step_N/GROUP.jsonl`` (skipped when they exist).

    Returns:
        One row per checkpoint: ``step``, ``nsr``, ``accuracy``, ``macro_recall``, ``value_rmse``,
        ``value_mae``, ``value_accuracy`` and ``episodes``.
    """
    rows = []
    for ckpt in list_checkpoints(Path(run) / "checkpoints"):
        step = int(_STEP.search(ckpt.name).group(1))
        factory, kwargs = agent_factory(ckpt)
        traces: list[EpisodeTrace] = []
        for group in suite_groups("sim"):
            path = Path(out) / f"step_{step:09d}" / f"{group.name}.jsonl"
            traces += evaluate_to_jsonl(path, factory, f"sim/{group.name}", split=split, episodes=episodes_per_group,
                                        algo="curve", expert_factory=planner_factory,
                                        env_kwargs=kwargs if not path.exists() else None, max_steps=max_steps)
        rows.append(curve_row(step, traces))
    return rows


def curve_row(step: int, traces: Sequence[EpisodeTrace]) -> dict[str, Any]:
    """The learning-curve figures of one checkpoint's records."""
    m = aggregate_metrics(traces)
    return {"step": step, "episodes": int(m["episodes"]), "nsr": m["nsr"], "accuracy": m["accuracy"],
            "macro_recall": m["macro_recall"], "value_rmse": m["value_rmse"], "value_mae": m["value_mae"],
            "value_accuracy": T.value_accuracy(traces)}


def curves_frame(out: str | Path) -> pd.DataFrame:
    """All learning-curve rows of a run directory (``agent, seed`` + :func:`curve_row` columns)."""
    rows = []
    base = Path(out) / "curves"
    for folder in sorted(base.glob("*/seed*/step_*")):
        files = sorted(folder.glob("*.jsonl"))
        if not files:
            continue
        traces = [t for f in files for t in read_jsonl(f)]
        rows.append({"agent": folder.parent.parent.name, "seed": int(folder.parent.name[4:]),
                     **curve_row(int(folder.name[5:]), traces)})
    return pd.DataFrame(rows)


def training_frame(out: str | Path, name: str) -> pd.DataFrame:
    """One metric of every run's ``metrics.csv``: ``agent, seed, step, value, wall_s`` (wall clock since the
    run's first row, which counts the pauses of a resumed run; :func:`training_time` does not). A resumed
    run logs the steps after its last checkpoint again: the last row of each step is kept."""
    rows = []
    for csv in sorted((Path(out) / "runs").glob("*/seed*/metrics.csv")):
        frame = pd.read_csv(csv)
        if frame.empty:
            continue
        start = float(frame["wall_time"].min())
        part = frame[frame["name"] == name].drop_duplicates("step", keep="last")
        for rec in part.itertuples(index=False):
            rows.append({"agent": csv.parent.parent.name, "seed": int(csv.parent.name[4:]), "step": int(rec.step),
                         "value": float(rec.value), "wall_s": float(rec.wall_time) - start})
    return pd.DataFrame(rows, columns=["agent", "seed", "step", "value", "wall_s"])


def training_time(sps: pd.DataFrame) -> pd.DataFrame:
    """Cumulative training wall-clock per run from its ``charts/SPS`` rows, in ``value`` (seconds).

    Each SPS row covers the steps since the previous row at the rate measured over them, so the time
    to step ``s`` is the sum of ``Δstep / SPS`` up to ``s``. Unlike row timestamps this leaves out the
    pause of an interrupted and resumed run (its first window after the resume starts when it restarted).
    """
    parts = []
    for _, part in sps.groupby(["agent", "seed"], sort=False):
        part = part.sort_values("step").copy()
        spans = part["step"].diff().fillna(part["step"].iloc[0]).clip(lower=0)
        part["value"] = (spans / part["value"].clip(lower=1e-9)).cumsum()
        parts.append(part)
    return pd.concat(parts, ignore_index=True) if parts else sps


# --------------------------------------------------------------------------- resources, GIFs


def measure_resources(checkpoints: Mapping[str, str | Path], path: str | Path, runs: int = 100,
                      torch_rss: Sequence[str] | None = None) -> dict[str, Any]:
    """Table 9 measurements of each ``{agent: checkpoint}`` into ``path`` (JSON; skipped when it exists).

    Args:
        checkpoints: the agents to measure.
        path: output JSON (``{"machine": ..., "models": [rows]}``).
        runs: timed calls per latency.
        torch_rss: agents whose torch-process peak RSS is measured (a fresh process each; ``None``: all).
    """
    path = Path(path)
    if path.exists():
        return json.loads(path.read_text())
    models = []
    for agent, ckpt in checkpoints.items():
        row = measure_agent(ckpt, runs, torch_rss=torch_rss is None or agent in torch_rss)
        models.append({"algorithm": T.label(agent), "agent": agent, **row})
    result = {"machine": machine(), "models": models}
    atomic_write_text(path, json.dumps(result, indent=1, default=float))
    return result


def episode_gif(factory: AgentFactory, suite: str, path: str | Path, env_kwargs: Mapping[str, Any] | None = None,
                max_frames: int = 120, max_steps: int | None = None, split: str = "test") -> Path:
    """One greedy episode on the first instance of ``suite`` as a captioned GIF (skipped when ``path`` exists)."""
    path = Path(path)
    if not path.exists():
        captioned_gif(factory, suite, path, split, 0, 0, dict(env_kwargs or {}), max_frames, max_steps)
    return path


# --------------------------------------------------------------------------- tables, figures


def build_tables(traces: Sequence[EpisodeTrace], resources: Mapping[str, Any] | None) -> dict[str, pd.DataFrame]:
    """Every table from the records (and Table 9 from the measurements), plus the paper comparison."""
    tables = {name: build(traces) for name, build in T.BUILDERS.items()}
    tables["table9"] = T.table9((resources or {}).get("models", []))
    tables["table9_paper"] = T.table9_paper()
    tables["comparison"] = T.paper_comparison(tables)
    return dict(sorted(tables.items(), key=lambda kv: _table_order(kv[0])))


def _table_order(name: str) -> tuple[int, str]:
    digits = re.findall(r"\d+", name)
    return (int(digits[0]) if digits else 99, name)


TABLE_FILES = (*(f"table{k}" for k in range(2, 11)), "table9_paper", "comparison")


def write_tables(tables: Mapping[str, pd.DataFrame], folder: str | Path) -> Path:
    """Writes ``tables`` as ``folder/NAME.md`` + ``.csv`` (into a temporary folder renamed into place)."""
    folder = Path(folder)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}."))
    for name, frame in tables.items():
        title = T.TITLES.get(name, "Paper's Table 9 claims (Jetson boards)" if name == "table9_paper"
                             else "Where ours differ from the paper's figures")
        if frame.columns.empty:
            frame = pd.DataFrame({"note": ["no records for this table in this run"]})
        write_table(frame, tmp / name, digits=T.TABLE_DIGITS, title=title)
    if folder.exists():
        shutil.rmtree(folder)
    os.replace(tmp, folder)
    return folder


def write_figures(out: str | Path, traces: Sequence[EpisodeTrace], folder: str | Path) -> dict[str, Path]:
    """Figs 8–12 from the run directory's curves, training logs and records."""
    folder = Path(folder)
    curves = curves_frame(out)
    runtime = training_time(training_frame(out, "charts/SPS"))
    returns = training_frame(out, "charts/episodic_return")
    paths = {"fig8": F.fig8(curves, folder / "fig8.png"), "fig9": F.fig9(curves, runtime, folder / "fig9.png"),
             "fig10": F.fig10(curves, folder / "fig10.png"), "fig11": F.fig11(curves, folder / "fig11.png")}
    ours_train = returns[(returns["agent"] == OURS)] if len(returns) else returns
    train_series = {f"seed {s}": part.sort_values("step")["value"].to_numpy()
                    for s, part in ours_train.groupby("seed")} if len(ours_train) else {}
    tests = [t for t in T.select(traces, "sim", OURS)]
    test_series = {f"seed {s}": np.array([float(np.sum(t.reward)) for t in tests if t.seed == s])
                   for s in sorted({t.seed for t in tests})}
    paths["fig12"] = F.fig12(train_series, test_series, folder / "fig12.png")
    return paths
