"""``visnav bench env``: single-process environment throughput.

Two figures per resolution and scene (sunny dense, then heavy rain with every sensor noise on),
on ``VisNav-Dense-v0`` with uniformly random actions and one process on one core:

* ``step`` — env steps per second counting only ``step()`` calls (the simulator's speed);
* ``with_resets`` — wall-clock including every ``reset()``, which generates, checks and loads
  a fresh procedural instance (random actions crash often, so this is a worst case).

The native batched vector env (16 instances) is measured the same way. Two side-by-side
comparisons follow, each as a ratio from repeats interleaved in the same run (the machine's load
then affects both sides alike):

* ViZDoom (optional, ``pip install vizdoom``; skipped with a message when it is missing): its
  ``basic`` scenario at 160×120 with RGB and depth buffers, one tic per random action and a new
  episode whenever one ends, against ``VisNav-Urban-v0`` at 160×120 with resets;
* an earlier commit (``against``): the same probe (:mod:`visnav.bench.env_probe`) run in a git
  worktree of that commit and in this checkout, each in a fresh process.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import visnav
from visnav.bench import env_probe
from visnav.config import ConfigError
from visnav.envs.scenario_source import WORLD_CACHE

RESOLUTIONS = ((64, 64), (160, 120))
#: steps/s targets (step only, with resets; ``None`` = none) of the sunny dense scene
TARGETS = {(64, 64): (15_000, 10_000), (160, 120): (7_500, None)}
VIZDOOM_TARGET = 2.0  # visnav urban with resets / ViZDoom basic, both at 160x120
#: what the comparison with an earlier commit measures: (env id, width, height)
AGAINST_CASES = (("VisNav-Dense-v0", 64, 64), ("VisNav-Urban-v0", 160, 120))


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


def _vizdoom(width: int, height: int, steps: int, seed: int) -> float:
    """ViZDoom's ``basic`` scenario: steps/s with new episodes included (one tic per action)."""
    import vizdoom as vzd

    game = vzd.DoomGame()
    game.load_config(os.path.join(vzd.scenarios_path, "basic.cfg"))
    ini = tempfile.TemporaryDirectory(prefix="visnav-vizdoom-")
    game.set_doom_config_path(os.path.join(ini.name, "_vizdoom.ini"))  # not into the working directory
    game.set_window_visible(False)
    game.set_sound_enabled(False)
    game.set_screen_resolution(getattr(vzd.ScreenResolution, f"RES_{width}X{height}"))
    game.set_screen_format(vzd.ScreenFormat.RGB24)
    game.set_depth_buffer_enabled(True)  # RGB-D, as the visnav env delivers
    game.set_seed(seed)
    game.init()
    n = len(game.get_available_buttons())
    buttons = np.eye(n).tolist()
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, n, size=steps).tolist()
    try:
        game.new_episode()
        t0 = time.perf_counter()
        for a in actions:
            game.make_action(buttons[a], 1)
            if game.is_episode_finished():
                game.new_episode()
            else:
                state = game.get_state()
                frames = (state.screen_buffer, state.depth_buffer)  # read the frames, as an agent does
                del frames
        return steps / (time.perf_counter() - t0)
    finally:
        game.close()
        ini.cleanup()


def compare_vizdoom(steps: int, seed: int, repeats: int) -> dict[str, Any]:
    """visnav urban with resets against ViZDoom ``basic``, both at 160×120, interleaved repeats.

    Returns:
        ``{"skipped": reason}`` without ViZDoom; else the median steps/s of each, the ratio of the
        medians and the range of the per-repeat ratios.
    """
    if importlib.util.find_spec("vizdoom") is None:
        return {"skipped": "ViZDoom is not installed (pip install vizdoom): side-by-side skipped"}
    ours, theirs = [], []
    for _ in range(repeats):
        WORLD_CACHE.clear()  # every reset generates a fresh instance, as in the first repeat
        ours.append(env_probe.measure("VisNav-Urban-v0", 160, 120, steps, seed)["with_resets"])
        theirs.append(_vizdoom(160, 120, steps, seed))
    return _comparison(ours, theirs) | {"target": VIZDOOM_TARGET}


def _comparison(ours: list[float], theirs: list[float]) -> dict[str, Any]:
    ratios = [a / b for a, b in zip(ours, theirs, strict=True)]
    return {"ours_sps": round(statistics.median(ours)), "theirs_sps": round(statistics.median(theirs)),
            "ratio": round(statistics.median(ours) / statistics.median(theirs), 3),
            "ratio_range": [round(min(ratios), 3), round(max(ratios), 3)]}


@contextlib.contextmanager
def _worktree(rev: str) -> Iterator[tuple[Path, str]]:
    """A temporary detached git worktree of ``rev`` in this checkout; yields its path and commit."""
    root = Path(visnav.__file__).resolve().parents[1]

    def git(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True)

    if not (root / ".git").exists():
        raise ConfigError(f"--against needs visnav run from a git checkout; {root} is not one")
    found = git("rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}")
    if found.returncode != 0:
        raise ConfigError(f"--against: {rev!r} is not a commit of {root}")
    commit = found.stdout.strip()
    with tempfile.TemporaryDirectory(prefix="visnav-bench-") as tmp:
        path = Path(tmp) / "tree"
        added = git("worktree", "add", "--detach", str(path), commit)
        if added.returncode != 0:
            raise RuntimeError(f"git worktree add failed: {added.stderr.strip()}")
        try:
            yield path, commit
        finally:
            git("worktree", "remove", "--force", str(path))


def _probe(root: Path, env_id: str, width: int, height: int, steps: int, seed: int) -> dict[str, float]:
    """:func:`env_probe.measure` in a fresh process whose ``import visnav`` is the checkout at ``root``."""
    source = Path(env_probe.__file__).read_text()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run([sys.executable, "-c", source, env_id, str(width), str(height), str(steps), str(seed)],
                          cwd=root, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"env probe in {root} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def compare_against(rev: str, steps: int, seed: int, repeats: int) -> dict[str, Any]:
    """This checkout against commit ``rev``: each of :data:`AGAINST_CASES`, step only and with
    resets, from ``repeats`` interleaved pairs of fresh processes.

    Raises:
        ConfigError: not a git checkout, or ``rev`` is no commit of it.
    """
    here = Path(visnav.__file__).resolve().parents[1]
    with _worktree(rev) as (old, commit):
        rows = []
        for env_id, width, height in AGAINST_CASES:
            ours: dict[str, list[float]] = {"step": [], "with_resets": []}
            theirs: dict[str, list[float]] = {"step": [], "with_resets": []}
            for _ in range(repeats):
                for root, into in ((here, ours), (old, theirs)):
                    figures = _probe(root, env_id, width, height, steps, seed)
                    for key in into:
                        into[key].append(figures[key])
            for key in ("step", "with_resets"):
                rows.append({"env": env_id, "resolution": f"{width}x{height}", "measure": key,
                             **_comparison(ours[key], theirs[key])})
    return {"rev": rev, "commit": commit, "rows": rows}


def run(steps: int = 20_000, seed: int = 0, extra: dict[str, dict[str, Any]] | None = None,
        against: str | None = None, repeats: int = 3) -> dict[str, Any]:
    """Measure and return the figures (also the machine description).

    Args:
        steps: env steps per measurement.
        seed: seed of the scenes and the random actions.
        extra: further scenes (name → env kwargs) after the sunny dense one; ``None`` = heavy rain
            with every sensor noise on.
        against: an earlier commit to compare with (:func:`compare_against`); ``None`` = none.
        repeats: interleaved repeats of each side-by-side comparison.

    Raises:
        ConfigError: ``repeats`` below 1, or ``against`` not usable (see :func:`compare_against`).
    """
    if repeats < 1:
        raise ConfigError(f"repeats must be at least 1, got {repeats}")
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
            # an empty world cache for each: the scenes and the vector env draw the same instances
            WORLD_CACHE.clear()
            single = env_probe.measure("VisNav-Dense-v0", width, height, steps, seed, **kwargs)
            WORLD_CACHE.clear()
            vec = _vector("VisNav-Dense-v0", width, height, steps, seed, **kwargs)
            step_target, resets_target = TARGETS[(width, height)]
            results["rows"].append({
                "scene": scene, "resolution": f"{width}x{height}",
                "step_sps": round(single["step"]), "with_resets_sps": round(single["with_resets"]),
                "vector16_sps": round(vec["with_resets"]), "step_target_sps": step_target,
                "with_resets_target_sps": resets_target,
            })
    results["vizdoom"] = compare_vizdoom(steps, seed, repeats)
    if against is not None:
        results["against"] = compare_against(against, steps, seed, repeats)
    return results


def _target(value: int | None) -> str:
    return "–" if value is None else f"≥ {value:,}"


def to_markdown(results: dict[str, Any]) -> str:
    lines = [
        f"Machine: {results['machine']['cpu']} ({results['machine']['cores']} cores), "
        f"Python {results['machine']['python']}, {results['date']}",
        "",
        "| scene | resolution | env steps/s (step only) | incl. resets | vector env ×16 | target step / resets |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in results["rows"]:
        lines.append(f"| {r['scene']} | {r['resolution']} | {r['step_sps']:,} | {r['with_resets_sps']:,} | "
                     f"{r['vector16_sps']:,} | {_target(r['step_target_sps'])} / "
                     f"{_target(r['with_resets_target_sps'])} |")
    vz = results.get("vizdoom")
    if vz is not None:
        lines.append("")
        if "skipped" in vz:
            lines.append(vz["skipped"])
        else:
            lines += [
                "| 160x120, resets included | visnav urban steps/s | ViZDoom basic steps/s | ratio (range) | target |",
                "|---|---:|---:|---:|---:|",
                f"| median of interleaved repeats | {vz['ours_sps']:,} | {vz['theirs_sps']:,} | "
                f"{vz['ratio']:.2f}× ({vz['ratio_range'][0]:.2f}–{vz['ratio_range'][1]:.2f}) | "
                f"≥ {vz['target']:.0f}× |",
            ]
    ag = results.get("against")
    if ag is not None:
        lines += [
            "",
            f"| env | resolution | measure | this checkout | {ag['rev']} ({ag['commit'][:7]}) | ratio (range) |",
            "|---|---|---|---:|---:|---:|",
        ]
        for r in ag["rows"]:
            lines.append(f"| {r['env']} | {r['resolution']} | {r['measure'].replace('_', ' ')} | {r['ours_sps']:,} | "
                         f"{r['theirs_sps']:,} | {r['ratio']:.2f}× ({r['ratio_range'][0]:.2f}–"
                         f"{r['ratio_range'][1]:.2f}) |")
    return "\n".join(lines)
