"""``visnav bench train``: training env-steps/s of improved-reinforce vs SB3 A2C and PPO.

All learners train on the same env in one run: ``VisNav-Straight-v0`` at 64×64 RGB-D through the
native batched vector env (SB3 drives it through :class:`visnav.algos.sb3_base.SB3VecEnv`), torch
on 1 thread (the training default; see ``CommonConfig.torch_threads``).

* improved-reinforce: its default config (``paper_cnn``, 16 envs, ``n_steps`` 5).
* SB3 A2C and PPO, ``MultiInputPolicy`` with SB3's defaults, including one env (what
  ``A2C("MultiInputPolicy", env)`` gives): ``CombinedExtractor`` (a NatureCNN per image key);
  A2C RMSprop 7e-4, ``n_steps`` 5; PPO ``n_steps`` 2048, 10 epochs of minibatch 64. The throughput
  targets (≥ 10× PPO, ≥ 3× A2C) are ratios to these.
* For reference also SB3 A2C on the same 16 envs (batched inference, a stricter comparison).

Each figure is steady state: env steps per wall-clock second after the first update (warm-up:
JIT, allocator, oneDNN primitive caches), over whole rollout + update cycles.

``--workers 1,2`` measures instead the shipped recipe (``visnav.pretrained.recipe_path()``: improved-reinforce
with its planner-labelled warm start, which is what the recipe trains in for 90 % of its steps) in this
process and with each number of rollout workers, in both worker modes; the ratios are to one worker of the
same mode.
"""

from __future__ import annotations

import csv
import datetime as dt
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.callbacks import BaseCallback

from visnav.algos.envs import make_vector_env
from visnav.algos.sb3_base import SB3VecEnv, silent_logger
from visnav.config import load_yaml
from visnav.pretrained import recipe_path
from visnav.train import train

ENV_ID = "VisNav-Straight-v0"
NUM_ENVS = 16
TARGETS = {"ppo": 10.0, "a2c": 3.0}


def _steady_sps(steps: int, config: dict[str, Any] | None = None, **overrides: Any) -> tuple[float, int]:
    """Env steps/s of an improved-reinforce run from the end of its first log window to its last one."""
    with tempfile.TemporaryDirectory() as tmp:
        train("improved-reinforce", Path(tmp) / "run", config=config, total_steps=steps, eval_every=0, eval_episodes=1,
              checkpoint_every=0, log_every=max(steps // 10, 1), progress=False, **overrides)
        with (Path(tmp) / "run" / "metrics.csv").open() as fh:
            rows = [(int(r["step"]), float(r["wall_time"])) for r in csv.DictReader(fh) if r["name"] == "charts/SPS"]
    (s0, t0), (s1, t1) = rows[0], rows[-1]
    return (s1 - s0) / (t1 - t0), s1 - s0


def _improved_reinforce(steps: int, threads: int) -> dict[str, Any]:
    sps, measured = _steady_sps(steps, env_id=ENV_ID, num_envs=NUM_ENVS, torch_threads=threads)
    return {"sps": sps, "steps": measured, "encoder": "paper_cnn", "n_steps": 5}


WORKERS_TARGET = 1.6
"""``--workers 2`` against ``--workers 1``: the env-steps/s ratio to reach on 2 cores."""


def run_workers(workers: list[int], steps: int = 16_000, modes: tuple[str, ...] = ("sync", "async"),
                repeats: int = 3, json_output: bool = False) -> dict[str, Any]:
    """Env-steps/s of the shipped recipe in this process and with each count of rollout workers.

    The rows of one repeat run one after another (in-process, then each mode with each count), and the repeats
    interleave, so a slow spell of a shared machine touches every row alike; figures are medians over the
    repeats, and each ratio is the median of the repeats' own ratios to one worker of that mode.

    Args:
        workers: worker counts (each ≥ 1), e.g. ``[1, 2]``.
        steps: env steps per measurement.
        modes: worker modes to measure.
        repeats: interleaved repeats.
        json_output: only return the figures (the CLI prints them as JSON).
    """
    recipe = load_yaml(recipe_path())
    cases = [(0, "in-process")] + [(n, mode) for mode in modes for n in workers]
    measured: dict[tuple[int, str], list[float]] = {case: [] for case in cases}
    for _ in range(repeats):
        for n, mode in cases:
            extra = {"workers": n, "worker_mode": mode} if n else {}
            measured[(n, mode)].append(_steady_sps(steps, recipe, **extra)[0])
    results: dict[str, Any] = {
        "recipe": recipe_path().name, "env": f"{recipe['env_id']} {recipe.get('env_kwargs', {})}",
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}",
        "date": dt.date.today().isoformat(), "steps": steps, "repeats": repeats, "rows": []}
    for n, mode in cases:
        row: dict[str, Any] = {"workers": n, "mode": mode, "sps": float(np.median(measured[(n, mode)])),
                               "sps_each": measured[(n, mode)]}
        if n > 1 and (1, mode) in measured:
            ratios = [a / b for a, b in zip(measured[(n, mode)], measured[(1, mode)], strict=True)]
            row.update(ratio_to_one_worker=float(np.median(ratios)), ratio_range=[min(ratios), max(ratios)])
        results["rows"].append(row)
    if not json_output:
        print(workers_markdown(results))
    return results


def workers_markdown(results: dict[str, Any]) -> str:
    """A Markdown table of :func:`run_workers`' figures."""
    lines = [f"The shipped recipe ({results['recipe']}, {results['env']}), {results['steps']:,} env steps per row, "
             f"median of {results['repeats']} interleaved repeats; {results['machine']}; {results['date']}.", "",
             "| workers | mode | env-steps/s | ÷ one worker (range) | target |", "|---:|---|---:|---:|---:|"]
    for row in results["rows"]:
        ratio = row.get("ratio_to_one_worker")
        shown = f"{ratio:.2f}× ({row['ratio_range'][0]:.2f}–{row['ratio_range'][1]:.2f})" if ratio else "—"
        target = "—"
        if ratio and row["workers"] == 2 and row["mode"] == "sync":  # the target's mode (reproducible)
            target = f"≥ {WORKERS_TARGET}× ({'met' if ratio >= WORKERS_TARGET else 'missed'})"
        label = row["workers"] or "— (in-process)"
        lines.append(f"| {label} | {row['mode']} | {row['sps']:,.0f} | {shown} | {target} |")
    return "\n".join(lines)


def _sb3(name: str, n_envs: int, rollouts: int, threads: int) -> dict[str, Any]:
    torch.set_num_threads(threads)
    env = SB3VecEnv(make_vector_env(ENV_ID, n_envs))
    model = (PPO if name == "ppo" else A2C)("MultiInputPolicy", env, seed=0, device="cpu", verbose=0)
    model.set_logger(silent_logger())
    marks: list[tuple[int, float]] = []

    class Marks(BaseCallback):
        def _on_rollout_start(self) -> None:
            marks.append((self.num_timesteps, time.perf_counter()))

        def _on_step(self) -> bool:
            return True

    rollout = model.n_steps * n_envs
    model.learn(total_timesteps=rollout * rollouts, callback=Marks())
    end = (model.num_timesteps, time.perf_counter())
    env.close()
    (s0, t0) = marks[1]  # after the first rollout + update
    return {"sps": (end[0] - s0) / (end[1] - t0), "steps": end[0] - s0, "n_envs": n_envs, "n_steps": model.n_steps,
            "samples_per_update": rollout}


def run(steps: int = 20_000, json_output: bool = False, threads: int = 1) -> dict[str, Any]:
    """Measures the three learners; returns the figures (and prints Markdown unless ``json_output``).

    Args:
        steps: env steps of the improved-reinforce measurement (A2C gets about ``steps / 5``, PPO
            three 2,048-step rollouts: they are 5–20× slower).
        json_output: only return the figures (the CLI prints them as JSON).
        threads: torch threads for all three.
    """
    results: dict[str, Any] = {
        "env": f"{ENV_ID} 64x64 RGB-D, {NUM_ENVS} envs (native batched vector env)",
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}"
                   f" ({threads} threads)",
        "date": dt.date.today().isoformat(),
    }
    results["improved_reinforce"] = _improved_reinforce(steps, threads)
    results["a2c"] = _sb3("a2c", 1, max(steps // 25, 20), threads)
    results["ppo"] = _sb3("ppo", 1, 3, threads)
    results["a2c_16_envs"] = _sb3("a2c", NUM_ENVS, max(steps // (25 * NUM_ENVS), 20), threads)
    results["ratio_vs_a2c_16_envs"] = results["improved_reinforce"]["sps"] / results["a2c_16_envs"]["sps"]
    ir = results["improved_reinforce"]["sps"]
    for name in ("ppo", "a2c"):
        ratio = ir / results[name]["sps"]
        results[f"ratio_vs_{name}"] = ratio
        results[f"target_vs_{name}_met"] = ratio >= TARGETS[name]
    if not json_output:
        print(to_markdown(results))
    return results


def to_markdown(results: dict[str, Any]) -> str:
    """A Markdown table of :func:`run`'s figures."""
    lines = [f"Training throughput on {results['env']}; {results['machine']}; {results['date']}.", "",
             "| learner | env-steps/s | improved-reinforce ÷ learner | target |", "|---|---:|---:|---:|",
             f"| improved-reinforce (paper_cnn, n_steps 5) | {results['improved_reinforce']['sps']:,.0f} | — | — |"]
    labels = {"a2c": "SB3 A2C (MultiInputPolicy, defaults: 1 env)",
              "ppo": "SB3 PPO (MultiInputPolicy, defaults: 1 env)"}
    for name, label in labels.items():
        met = "met" if results[f"target_vs_{name}_met"] else "missed"
        lines.append(f"| {label} | {results[name]['sps']:,.0f} | {results[f'ratio_vs_{name}']:.1f}× | "
                     f"≥ {TARGETS[name]:.0f}× ({met}) |")
    lines.append(f"| SB3 A2C (MultiInputPolicy, 16 envs) | {results['a2c_16_envs']['sps']:,.0f} | "
                 f"{results['ratio_vs_a2c_16_envs']:.1f}× | — |")
    return "\n".join(lines)
