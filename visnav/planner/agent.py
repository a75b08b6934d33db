"""The classical planner as a driving agent, and its own episode runner."""

from __future__ import annotations

import csv
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from visnav.planner import rollout as RO
from visnav.planner.config import PlannerConfig
from visnav.planner.search import ClassicalPlanner, _simulator_of, planning_time_stats
from visnav.sim import kernels as K
from visnav.sim import world as W


def is_deadlocked(target: Any, index: int = 0) -> bool:
    """True when the robot stands still in the yield zone of a moving agent ahead of it
    (anywhere in its forward half-plane).

    Agents wait for a robot standing just ahead of them (see
    :func:`visnav.sim.kernels.update_agents`) and the robot has no reverse gear, so in this
    state neither ever moves again: an episode that times out like this was lost to the
    scenario (a generator problem, see ``docs/planner.md``), not to a planning error.
    """
    sim, i = _simulator_of(target, index)
    robot = sim.robot[i]
    if abs(robot[K.R_VL] + robot[K.R_VR]) > 0.2:
        return False
    wb = sim.worlds
    n = int(wb.obs_n[i])
    moving = (wb.dynamics[i, :n, W.DYN_MODE] != W.MODE_STATIC) & (wb.obstacles[i, :n, W.OBS_COLLIDES] != 0)
    agents = np.ascontiguousarray(wb.obstacles[i, :n][moving])
    return RO.blocked_agents(agents, len(agents), robot[K.R_X], robot[K.R_Y], robot[K.R_YAW], sim.phys,
                             0.0) > 0


class PlannerAgent:
    """The classical planner behind the common agent interface (``reset``, ``act``).

    It is privileged, so it is bound to the env whose simulator it reads; ``obs`` is ignored.

    Args:
        env: the env the agent drives (any wrapper of a :class:`VisNavEnv`).
        config: planner parameters.

    Attributes:
        planning_time_s: compute time of the last ``act``'s decision, wall-clock seconds (the
            planner's ``planning_time``; building a world's planning map is not part of it); NaN
            before the first ``act``. The evaluation runner records it as ``planning_latency_s``.
    """

    def __init__(self, env: Any, config: PlannerConfig | None = None) -> None:
        self.env = env
        self.planner = ClassicalPlanner(config)
        self.planning_time_s = float("nan")

    def reset(self) -> None:
        """Call at episode start, after ``env.reset()``."""
        self.planner.reset(self.env)

    def act(self, obs: Any = None, deterministic: bool = True) -> int:
        """The planner's action for the env's current state."""
        del obs, deterministic
        action = self.planner.act(self.env)
        self.planning_time_s = float(self.planner.planning_time)
        return action


def run_planner(env_id: str, episodes: int, seed: int, out: Path | str | None = None,
                config: PlannerConfig | None = None, **env_kwargs: Any) -> dict[str, Any]:
    """Drive ``episodes`` episodes of ``env_id`` with the planner (no learning).

    Episode ``k`` uses ``env.reset(seed=seed + k)``. With ``out`` set, writes
    ``out/episodes.csv`` (one row per episode), ``out/summary.json`` and ``out/config.json``.

    Returns:
        ``success_rate`` and ``collision_rate`` (fractions), ``timeout_rate``,
        ``deadlock_rate`` (timeouts standing in a waiting agent's way, see
        :func:`is_deadlocked`), ``failed_seeds``, ``episodes``,
        planning time median/p95/max in ms, ``map_time_ms_median`` and the per-episode records.
    """
    import gymnasium as gym

    import visnav  # noqa: F401  (registers the env IDs)

    env_kwargs.setdefault("width", 32)
    env_kwargs.setdefault("height", 32)
    env = gym.make(env_id, **env_kwargs)
    agent = PlannerAgent(env, config)
    records: list[dict[str, Any]] = []
    map_times: list[float] = []
    try:
        for k in range(episodes):
            records.append(_run_episode(env, agent, seed + k))
            map_times.append(agent.planner.map_time)
    finally:
        env.close()
    summary = _summarise(env_id, seed, records, agent.planner.planning_times, map_times)
    if out is not None:
        _write_run(Path(out), summary, records, agent.planner.config, env_kwargs)
    summary["records"] = records
    return summary


def _run_episode(env: Any, agent: PlannerAgent, seed: int) -> dict[str, Any]:
    _, info = env.reset(seed=seed)
    agent.reset()
    start = len(agent.planner.planning_times)
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(agent.act())
        steps += 1
        if terminated or truncated:
            break
    times = agent.planner.planning_times[start:]
    scenario = env.unwrapped.scenario_info()
    return {
        "seed": seed, "scenario_seed": scenario.get("seed"), "success": bool(info["success"]),
        "collision": bool(info["collision"]), "collision_kind": info["collision_kind"],
        "timeout": bool(info["timeout"]), "deadlock": bool(info["timeout"]) and is_deadlocked(env),
        "steps": steps, "sim_time": info["sim_time"],
        "route_completion": info["route_completion"], "planning_time_ms_median": float(np.median(times) * 1e3),
    }


def _summarise(env_id: str, seed: int, records: list[dict[str, Any]], times: list[float],
               map_times: list[float]) -> dict[str, Any]:
    n = max(1, len(records))
    return {
        "env_id": env_id, "seed": seed, "episodes": len(records),
        "success_rate": sum(r["success"] for r in records) / n,
        "collision_rate": sum(r["collision"] for r in records) / n,
        "timeout_rate": sum(r["timeout"] for r in records) / n,
        "deadlock_rate": sum(r["deadlock"] for r in records) / n,
        "failed_seeds": [r["seed"] for r in records if not r["success"]],
        **planning_time_stats(times),
        "map_time_ms_median": float(np.median(map_times) * 1e3) if map_times else float("nan"),
    }


def _write_run(out: Path, summary: dict[str, Any], records: list[dict[str, Any]], config: PlannerConfig,
               env_kwargs: dict[str, Any]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with (out / "episodes.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(records[0]) if records else ["seed"])
        writer.writeheader()
        writer.writerows(records)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "config.json").write_text(json.dumps({"planner": asdict(config), "env_kwargs": env_kwargs},
                                                indent=2, default=str))


def train_planner(cfg: Any, run: Any) -> dict[str, Any]:
    """``visnav train --algo planner``: nothing to learn; drives ``cfg.eval_episodes`` episodes
    of ``cfg.env_id`` from ``cfg.eval_seed`` on (held-out scenes, as a learner's evaluation)
    and writes the per-episode CSV and summary into the run folder.

    Args:
        cfg: the run's :class:`visnav.algos.config.CommonConfig`.
        run: the run (its folder receives ``episodes.csv``, ``summary.json``, ``config.json``).
    """
    summary = run_planner(cfg.env_id, cfg.eval_episodes, cfg.eval_seed, out=run.out, **dict(cfg.env_kwargs))
    summary.pop("records", None)
    return {"step": 0, "eval": {"success_rate": summary["success_rate"], "collision_rate": summary["collision_rate"]},
            "planning_time_ms_median": summary["planning_time_ms_median"],
            "planning_time_ms_p95": summary["planning_time_ms_p95"]}

