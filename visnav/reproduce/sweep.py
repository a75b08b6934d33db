"""``visnav sweep``: one config trained under every combination of a grid and several seeds, as Ray Tune trials.

    visnav sweep --config configs/improved_reinforce.yaml --grid learning_rate=1e-4,3e-4 --grid n_steps=5,16 \\
        --seeds 1,2,3 --out runs/sweep_lr

Every trial is one ``visnav train`` run in ``OUT/trials/<setting>/seed<S>``: the config file, then the setting's
values (dotted keys reach into mappings, as with ``--set``), then the seed. The trials run as Ray Tune trials
with ``--cpus-per-trial`` CPUs each, on a Ray instance of the command on this machine (127.0.0.1, stopped at the
end) or on the cluster at ``--ray ADDR``; on a cluster ``OUT`` must be on a file system every node mounts at the
same path. A trial whose run folder holds a finished run of the same config is not run again, so a re-run only
trains what failed or was never trained; an interrupted trial resumes from its last checkpoint.

The result is ``OUT/sweep.md`` and ``OUT/sweep.csv`` (one row per setting: the metric's mean over the seeds with
its 95 % t-interval and every seed's value, and the trials that failed with their error) and ``OUT/sweep.png``
(the metric of each setting with its seeds and interval). The metric is the run's final greedy evaluation:
``success_rate`` (percent) or ``episodic_return``.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy import stats

from visnav.cluster import RaySession
from visnav.config import ConfigError, load_yaml, parse_yaml, set_dotted, to_dict
from visnav.eval.tables import write_table
from visnav.train import resolve_config, train

METRICS = ("success_rate", "episodic_return")
"""What a sweep compares: a key of the runs' final evaluation."""


@dataclass(frozen=True)
class Trial:
    """One run of the sweep: a setting (grid key → value) and a seed."""

    setting: tuple[tuple[str, Any], ...]
    seed: int

    @property
    def setting_name(self) -> str:
        """The setting as a folder name, e.g. ``learning_rate=0.0003__n_steps=5``."""
        return "__".join(re.sub(r"[^A-Za-z0-9.=+-]+", "_", f"{k}={_shown(v)}") for k, v in self.setting) or "base"

    def folder(self, out: Path) -> Path:
        return out / "trials" / self.setting_name / f"seed{self.seed}"

    def overrides(self) -> dict[str, Any]:
        """The setting as config overrides (dotted keys nested), with the seed."""
        nested: dict[str, Any] = {}
        for key, value in self.setting:
            set_dotted(nested, key, value)
        return {**nested, "seed": self.seed}


def _shown(value: Any) -> str:
    return json.dumps(value) if isinstance(value, (dict, list)) else str(value)


def trials(grid: Mapping[str, Sequence[Any]], seeds: Sequence[int]) -> list[Trial]:
    """Every combination of the grid's values, each with every seed (settings in grid order, then seeds)."""
    keys = list(grid)
    return [Trial(tuple(zip(keys, values, strict=True)), seed)
            for values in product(*(grid[k] for k in keys)) for seed in seeds]


def _resolved(algo: str, base: Mapping[str, Any], trial: Trial) -> dict[str, Any]:
    """The trial's config as its run folder's ``config.yaml`` reads back (tuples as lists)."""
    config = {"algo": algo, **to_dict(resolve_config(algo, base, {**trial.overrides(), "progress": False}))}
    return parse_yaml(yaml.safe_dump(config, sort_keys=False))


def finished(trial: Trial, resolved: Mapping[str, Any], out: Path) -> dict[str, Any] | None:
    """The stored result of ``trial`` if its folder holds a finished run of its config ``resolved`` (as
    :func:`_resolved` gives it), else ``None``.

    Raises:
        ConfigError: the folder holds a run of another config (the sweep's config file changed since).
    """
    folder = trial.folder(out)
    saved = folder / "config.yaml"
    if not saved.exists():
        return None
    if load_yaml(saved) != resolved:
        raise ConfigError(f"{folder} holds a run of another config (the config file or the grid changed); "
                          f"choose another --out")
    result = folder / "result.json"
    if not result.exists():
        return None  # started, not finished: the trial resumes it
    return json.loads(result.read_text())


def _run_trial(config: dict[str, Any]) -> None:
    """A Tune function trainable: trains one trial (resuming its folder) and reports its final evaluation."""
    from ray import tune

    spec = config["trial"]
    result = train(spec["algo"], spec["out"], config=spec["config"], resume=True, progress=False,
                   **spec["overrides"])
    tune.report({"value": float(result["eval"].get(spec["metric"], float("nan"))), "step": int(result["step"])})


def run_sweep(algo: str, config: Mapping[str, Any], grid: Mapping[str, Sequence[Any]], seeds: Sequence[int],
              out: str | Path, metric: str = "success_rate", address: str | None = None, cpus_per_trial: int = 1,
              log: Callable[[str], None] = print) -> dict[str, Any]:
    """Trains every trial not finished before (Ray Tune), then writes the table and the plot.

    Args:
        algo: the ``visnav train`` algorithm.
        config: the config every trial starts from (the config file's content).
        grid: key → the values it takes (keys are config fields, dotted into mappings).
        seeds: every setting is trained with each.
        out: the sweep folder.
        metric: one of :data:`METRICS`.
        address: a Ray cluster's address; ``None`` = a Ray instance of this process on this machine.
        cpus_per_trial: CPUs Tune reserves for each trial.
        log: where progress lines go.

    Returns:
        ``{"rows": the table's rows, "failed": {trial folder: error}, "table": path, "plot": path}``.

    Raises:
        ConfigError: an unknown metric or config key, a bad value, or a trial folder of another config.
    """
    if metric not in METRICS:
        raise ConfigError(f"metric: {metric!r} is not one of {', '.join(METRICS)}")
    out = Path(out).resolve()
    todo = trials(grid, seeds)
    resolved = {trial: _resolved(algo, config, trial) for trial in todo}  # every config valid before anything runs
    values: dict[Trial, float] = {}
    for trial in todo:
        done = finished(trial, resolved[trial], out)
        if done is not None:
            values[trial] = float(done["eval"].get(metric, float("nan")))
    pending = [t for t in todo if t not in values]
    log(f"sweep: {len(todo)} trials ({len(todo) // len(seeds)} settings x {len(seeds)} seeds); "
        f"{len(values)} finished before: skipped")
    failed: dict[Trial, str] = {}
    if pending:
        failed = _tune(algo, config, pending, out, metric, address, cpus_per_trial, values, log)
    rows = table_rows(list(grid), todo, values, failed, metric)
    table, _ = write_table(rows, out / "sweep", title=f"Sweep of {algo}: final {metric} per setting")
    plot = plot_sweep(rows, list(grid), metric, out / "sweep.png")
    log(f"sweep: table {table}, plot {plot}" + (f"; {len(failed)} trials FAILED" if failed else ""))
    return {"rows": rows, "failed": {str(t.folder(out)): e for t, e in failed.items()}, "table": table, "plot": plot}


def _tune(algo: str, config: Mapping[str, Any], pending: list[Trial], out: Path, metric: str, address: str | None,
          cpus_per_trial: int, values: dict[Trial, float], log: Callable[[str], None]) -> dict[Trial, str]:
    """Runs ``pending`` as Tune trials; fills ``values`` and returns the failed trials' errors."""
    os.environ.setdefault("TUNE_DISABLE_SIGINT_HANDLER", "1")  # Ctrl-C ends the command (and Ray), as elsewhere
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    specs = [{"algo": algo, "config": dict(config), "overrides": t.overrides(), "out": str(t.folder(out)),
              "metric": metric, "index": i} for i, t in enumerate(pending)]
    with RaySession(address) as session:
        from ray import tune

        log(f"sweep: running {len(pending)} trials on Ray ({session.cpus} CPUs, {cpus_per_trial} per trial)")
        tuner = tune.Tuner(
            tune.with_resources(_run_trial, {"cpu": cpus_per_trial}),
            param_space={"trial": tune.grid_search(specs)},
            tune_config=tune.TuneConfig(trial_dirname_creator=lambda t: f"trial_{t.config['trial']['index']}"),
            run_config=tune.RunConfig(name="tune", storage_path=str(out), verbose=0,
                                      failure_config=tune.FailureConfig(max_failures=0)))
        results = tuner.fit()
        failed: dict[Trial, str] = {}
        for result in results:
            trial = pending[result.config["trial"]["index"]]
            if result.error is not None:
                failed[trial] = _last_line(result.error)
            else:
                values[trial] = float(result.metrics.get("value", float("nan")))
    return failed


def _last_line(error: BaseException) -> str:
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return lines[-1] if lines else type(error).__name__


def table_rows(keys: Sequence[str], todo: Sequence[Trial], values: Mapping[Trial, float],
               failed: Mapping[Trial, str], metric: str) -> list[dict[str, Any]]:
    """One row per setting: the keys' values, the mean over its finished seeds with a 95 % t-interval, each seed's
    value, and the failed seeds with their errors."""
    rows = []
    for setting in dict.fromkeys(t.setting for t in todo):
        mine = [t for t in todo if t.setting == setting]
        got = [(t.seed, values[t]) for t in mine if t in values and np.isfinite(values[t])]
        scores = np.array([v for _, v in got])
        mean = float(scores.mean()) if len(scores) else float("nan")
        half = (float(stats.t.ppf(0.975, len(scores) - 1) * scores.std(ddof=1) / np.sqrt(len(scores)))
                if len(scores) > 1 else float("nan"))
        rows.append({**{k: _shown(v) for k, v in setting}, "seeds": len(got), f"{metric} mean": mean,
                     "95% low": mean - half, "95% high": mean + half,
                     "per seed": ", ".join(f"{s}: {v:.2f}" for s, v in got),
                     "failed": "; ".join(f"seed {t.seed}: {failed[t]}" for t in mine if t in failed)})
    return rows


def plot_sweep(rows: Sequence[Mapping[str, Any]], keys: Sequence[str], metric: str, path: Path) -> Path:
    """Each setting's mean with its 95 % t-interval and its seeds' values, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = ["\n".join(f"{k}={row[k]}" for k in keys) or "base" for row in rows]
    fig, ax = plt.subplots(figsize=(max(4.0, 1.4 * len(rows) + 1.5), 3.6))
    x = np.arange(len(rows))
    means = np.array([row[f"{metric} mean"] for row in rows], dtype=float)
    low = np.array([row["95% low"] for row in rows], dtype=float)
    high = np.array([row["95% high"] for row in rows], dtype=float)
    has = np.isfinite(low)
    ax.errorbar(x[has], means[has], yerr=[means[has] - low[has], high[has] - means[has]], fmt="o", capsize=5,
                color="tab:blue", label="mean, 95 % t-interval over seeds")
    ax.plot(x[~has], means[~has], "o", color="tab:blue")
    for i, row in enumerate(rows):
        seeds = [float(p.split(": ")[1]) for p in row["per seed"].split(", ") if p]
        ax.plot([i] * len(seeds), seeds, ".", color="0.5", label="a seed" if i == 0 and seeds else None)
        if row["failed"]:
            ax.annotate("failed trials", (i, np.nanmin([*seeds, 0.0]) if seeds else 0.0), color="tab:red",
                        ha="center", va="top", fontsize=8)
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_xlim(-0.6, len(rows) - 0.4)
    ax.set_ylabel(f"final {metric}" + (" (%)" if metric == "success_rate" else ""))
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.28), ncol=2, fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def parse_grid(items: Sequence[str]) -> dict[str, list[Any]]:
    """``KEY=V1,V2`` items as key → values (each value in YAML syntax, ``1e-4`` read as a number).

    Raises:
        ConfigError: an item without ``=``, a key given twice, or an empty value list.
    """
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--grid: expected KEY=V1,V2,..., got {item!r}")
        if key in grid:
            raise ConfigError(f"--grid: {key} is given twice")
        values = [parse_yaml(v.strip()) for v in text.split(",") if v.strip()]
        if not values:
            raise ConfigError(f"--grid: {key} has no values")
        grid[key] = values
    return grid
