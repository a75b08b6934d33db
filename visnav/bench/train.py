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

import torch
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.callbacks import BaseCallback

from visnav.algos.envs import make_vector_env
from visnav.algos.sb3_base import SB3VecEnv, silent_logger
from visnav.train import train

ENV_ID = "VisNav-Straight-v0"
NUM_ENVS = 16
TARGETS = {"ppo": 10.0, "a2c": 3.0}


def _improved_reinforce(steps: int, threads: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        train("improved-reinforce", Path(tmp) / "run", env_id=ENV_ID, total_steps=steps, num_envs=NUM_ENVS,
              eval_every=0, eval_episodes=1, checkpoint_every=0, log_every=max(steps // 10, 1),
              torch_threads=threads, progress=False)
        with (Path(tmp) / "run" / "metrics.csv").open() as fh:
            rows = [(int(r["step"]), float(r["wall_time"])) for r in csv.DictReader(fh) if r["name"] == "charts/SPS"]
    (s0, t0), (s1, t1) = rows[0], rows[-1]  # from the first log window's end to the last
    return {"sps": (s1 - s0) / (t1 - t0), "steps": s1 - s0, "encoder": "paper_cnn", "n_steps": 5}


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
