"""``visnav bench env``: single-process environment throughput.

Two figures per resolution and scene (sunny dense, then heavy rain with every sensor noise on),
on ``VisNav-Dense-v0`` with uniformly random actions and one process on one core:

* ``step`` — env steps per second counting only ``step()`` calls (the simulator's speed);
* ``with_resets`` — wall-clock including every ``reset()``, which generates, checks and loads
  a fresh procedural instance (random actions crash often, so this is a worst case).

The native batched vector env (16 instances) is measured the same way.
"""

from __future__ import annotations

import os
import platform
import time
from typing import Any

import gymnasium as gym
import numpy as np

import visnav  # noqa: F401  (registers the env IDs)

RESOLUTIONS = ((64, 64), (160, 120))
TARGETS = {(64, 64): 10_000, (160, 120): 7_500}


def _single(env_id: str, width: int, height: int, steps: int, seed: int, **kwargs: Any) -> dict[str, float]:
    env = gym.make(env_id, width=width, height=height, **kwargs)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    for _ in range(50):  # warm-up (JIT caches are loaded on first use)
        _, _, term, trunc, _ = env.step(int(rng.integers(6)))
        if term or trunc:
            env.reset()
    step_time = 0.0
    t_start = time.perf_counter()
    episodes = 0
    actions = rng.integers(0, 6, size=steps)
    for k in range(steps):
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(int(actions[k]))
        step_time += time.perf_counter() - t0
        if term or trunc:
            env.reset()
            episodes += 1
    total = time.perf_counter() - t_start
    env.close()
    return {"step": steps / step_time, "with_resets": steps / total, "episodes": episodes}


def _vector(env_id: str, width: int, height: int, steps: int, seed: int, num_envs: int = 16,
            **kwargs: Any) -> dict[str, float]:
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", width=width,
                       height=height, **kwargs)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    for _ in range(10):
        env.step(rng.integers(0, 6, size=num_envs))
    n_calls = max(1, steps // num_envs)
    t0 = time.perf_counter()
    for _ in range(n_calls):
        env.step(rng.integers(0, 6, size=num_envs))
    total = time.perf_counter() - t0
    env.close()
    return {"with_resets": n_calls * num_envs / total}


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


RAIN_AND_NOISE = {
    "rain + all noise": {
        "weather": "rain",
        "noise": {"rgb_snr_db": 20.0, "salt_pepper_density": 0.03, "depth_sigma_at_range": 0.3},
    }
}


def run(steps: int = 20_000, seed: int = 0, extra: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """Measure and return the figures (also the machine description).

    Args:
        steps: env steps per measurement.
        seed: seed of the scenes and the random actions.
        extra: further scenes (name → env kwargs) after the sunny dense one; ``None`` = heavy rain
            with every sensor noise on.
    """
    if extra is None:
        extra = RAIN_AND_NOISE
    results: dict[str, Any] = {
        "machine": {"cpu": cpu_name(), "cores": os.cpu_count(), "python": platform.python_version()},
        "date": time.strftime("%Y-%m-%d"),
        "rows": [],
    }
    scenes = {"sunny dense": {}}
    scenes.update(extra or {})
    for scene, kwargs in scenes.items():
        for width, height in RESOLUTIONS:
            single = _single("VisNav-Dense-v0", width, height, steps, seed, **kwargs)
            vec = _vector("VisNav-Dense-v0", width, height, steps, seed, **kwargs)
            results["rows"].append({
                "scene": scene, "resolution": f"{width}x{height}",
                "step_sps": round(single["step"]), "with_resets_sps": round(single["with_resets"]),
                "vector16_sps": round(vec["with_resets"]), "target_sps": TARGETS[(width, height)],
            })
    return results


def to_markdown(results: dict[str, Any]) -> str:
    lines = [
        f"Machine: {results['machine']['cpu']} ({results['machine']['cores']} cores), "
        f"Python {results['machine']['python']}, {results['date']}",
        "",
        "| scene | resolution | env steps/s (step only) | incl. resets | vector env ×16 | target |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in results["rows"]:
        lines.append(f"| {r['scene']} | {r['resolution']} | {r['step_sps']:,} | {r['with_resets_sps']:,} | "
                     f"{r['vector16_sps']:,} | ≥ {r['target_sps']:,} |")
    return "\n".join(lines)
