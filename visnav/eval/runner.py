"""Run an agent over a suite and record every episode as an :class:`EpisodeTrace`.

This is the one evaluation loop of visnav: ``visnav evaluate`` and ``visnav reproduce`` both use
:func:`evaluate` (and :func:`run_episode` for a single episode).

An *agent* has ``reset()`` (called at episode start) and ``act(obs, deterministic=True)`` taking
one raw observation as the env returns it and returning the command the env steps with: a discrete
action ``int``, or, for continuous-control agents (``continuous = True``, e.g. SAC/DDPG
:class:`visnav.agents.SB3Agent`), a ``(steering, speed)`` array together with
``discrete_action(command) -> int``, the discrete action recorded for the metrics (stability,
decision accuracy). Optionally ``value(obs) -> float`` (the critic in the env's reward units, for
the value metrics), ``planning_time_s`` (set by planners after each ``act``) and ``meta`` (the
checkpoint metadata; its ``config.seed`` is the training seed stored in ``trace.seed``).
Privileged agents (the classical planner) are built per environment by an *agent factory*
``factory(env) -> agent``; an expert labeller (same signature) labels every step with the
expert's action for the accuracy/recall metrics.

Seeds: ``trace.seed`` is the evaluated policy's **training** seed (the unit of the statistics,
see :mod:`visnav.eval.records`); the seed the env was reset with for the episode (its sensor-noise
stream) is ``trace.extra["env_seed"]``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from visnav.envs.nav_env import VisNavEnv
from visnav.envs.scenario_source import Instance
from visnav.envs.suite_source import SuiteSource, suite_env_kwargs
from visnav.eval.records import EpisodeTrace, TraceRecorder
from visnav.sim import world as W
from visnav.sim.geometry import to_frame
from visnav.sim.suite import SuiteInstance, get_suite

STATIC_COLLISIONS = {"box", "cone", "barrier", "wall", "parked_vehicle", "tunnel"}
CORRIDOR_MARGIN = 0.6  # metres beyond the moving agent's half-width: half a lane


class Agent(Protocol):
    """What the runner drives (see the module docstring for the optional members)."""

    def reset(self) -> None: ...

    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> int | np.ndarray: ...


AgentFactory = Callable[[VisNavEnv], Agent]


class _SequenceSource:
    """Hands out suite instances in order (one per reset)."""

    def __init__(self, source: SuiteSource) -> None:
        self.source = source
        self.next = 0

    def draw(self, rng: np.random.Generator) -> Instance:
        inst = self.source.instance(self.next % len(self.source))
        self.next += 1
        return inst


def collision_category(kind: str | None) -> str | None:
    """Map the env's collision kind to the metric categories (pedestrian, vehicle, static, kerb)."""
    if kind is None:
        return None
    return "static" if kind in STATIC_COLLISIONS else kind


def moving_obstacle_in_corridor(env: VisNavEnv, sensor_range: float) -> bool:
    """A moving agent ahead of the robot, within sensor range, in its lane corridor."""
    sim = env.sim
    n = int(sim.worlds.obs_n[0])
    if n == 0:
        return False
    obs = sim.worlds.obstacles[0, :n]
    moving = (sim.worlds.dynamics[0, :n, W.DYN_MODE] != W.MODE_STATIC) & (obs[:, W.OBS_ACTIVE] > 0)
    if not moving.any():
        return False
    ahead, side = to_frame(obs[moving, W.OBS_X], obs[moving, W.OBS_Y], *sim.robot[0, :3])
    half = obs[moving, W.OBS_HW] + CORRIDOR_MARGIN
    return bool(np.any((ahead > 0) & (ahead < sensor_range) & (np.abs(side) < half)))


@dataclass
class EpisodeSpec:
    """One evaluation episode: the instance and the env kwargs it needs."""

    instance: SuiteInstance
    env_kwargs: dict[str, Any]


def episode_specs(suite: str, split: str, episodes: int | None = None) -> list[EpisodeSpec]:
    """The episodes of a suite split (the first ``episodes`` instances, or all)."""
    instances = get_suite(suite, split)
    if episodes is not None:
        instances = instances[:episodes]
    return [EpisodeSpec(si, dict(si.env_kwargs)) for si in instances]


def _groups(specs: Sequence[EpisodeSpec]) -> Iterator[tuple[dict[str, Any], list[SuiteInstance]]]:
    """Consecutive runs of episodes sharing env kwargs (one env per run)."""
    key, batch, kwargs = None, [], {}
    for spec in specs:
        k = json.dumps(spec.env_kwargs, sort_keys=True)
        if k != key and batch:
            yield kwargs, batch
            batch = []
        key, kwargs = k, spec.env_kwargs
        batch.append(spec.instance)
    if batch:
        yield kwargs, batch


def suite_env(instances: Sequence[SuiteInstance], env_kwargs: Mapping[str, Any] | None = None,
              render_mode: str | None = None) -> VisNavEnv:
    """An env that plays ``instances`` in order, one per ``reset``.

    Args:
        instances: suite instances sharing their ``env_kwargs`` (the first one's are used).
        env_kwargs: env options on top of the instances' own (e.g. the policy's ``width``/``height``).
        render_mode: the env's render mode (``"rgb_array"`` for GIFs).

    Returns:
        The env; its ``k``-th reset loads ``instances[k % len(instances)]``.
    """
    merged = {**instances[0].env_kwargs, **(env_kwargs or {})}
    probe = VisNavEnv(layout="suite", **suite_env_kwargs(instances[0], **merged))
    env = VisNavEnv(config=probe.cfg, source=_SequenceSource(SuiteSource(probe.cfg, list(instances))),
                    render_mode=render_mode)
    probe.close()
    return env


def recorded_action(agent: Agent, command: Any) -> int:
    """The discrete action (0..5) recorded for the command ``agent.act`` returned.

    A continuous-control agent (``agent.continuous`` true) maps its command with
    ``agent.discrete_action`` (e.g. :func:`visnav.agents.nearest_discrete_action`); a discrete
    agent's command is the action itself.

    Raises:
        TypeError: a non-scalar command from an agent that does not declare itself continuous.
    """
    if getattr(agent, "continuous", False):
        return int(agent.discrete_action(command))
    arr = np.asarray(command)
    if arr.size != 1:
        raise TypeError(f"agent returned a command of shape {arr.shape}; a continuous-control agent must set "
                        "`continuous = True` and provide `discrete_action(command)`")
    return int(arr.reshape(-1)[0])


def training_seed(agent: Any, default: int = 0) -> int:
    """The training seed of a loaded agent (``agent.meta["config"]["seed"]``), else ``default``.

    Agents without training (the classical planner, scripted agents) have no metadata and get
    ``default``.
    """
    meta = getattr(agent, "meta", None)
    cfg = meta.get("config") if isinstance(meta, Mapping) else None
    seed = cfg.get("seed") if isinstance(cfg, Mapping) else None
    return int(seed) if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) else default


def run_episode(env: VisNavEnv, agent: Agent, expert: Agent | None, algo: str, seed: int,
                suite: str, split: str, max_steps: int | None = None, train_seed: int = 0,
                on_step: Callable[[VisNavEnv], None] | None = None) -> EpisodeTrace:
    """Drive one episode (the env's next instance) greedily and record it.

    Args:
        env: the env (e.g. from :func:`suite_env`).
        agent: the evaluated agent; the env steps with its command (see :func:`recorded_action`
            for the action recorded).
        expert: optional expert labeller (``expert_action`` of every step).
        algo: label stored in ``trace.algo``.
        seed: the env is reset with this seed (its noise stream); stored in ``extra["env_seed"]``.
        suite: label stored in ``trace.suite``.
        split: label stored in ``trace.split``.
        max_steps: cap on decisions (``None``: the env's own limits); a capped episode is a timeout.
        train_seed: the policy's training seed, stored in ``trace.seed``.
        on_step: called with the env after the reset and after every step (e.g. to render frames).

    Returns:
        The episode's trace.
    """
    obs, info = env.reset(seed=seed)
    agent.reset()
    if expert is not None:
        expert.reset()
    if on_step is not None:
        on_step(env)
    rec = TraceRecorder()
    has_value = callable(getattr(agent, "value", None))
    sensor_range = env.cfg.camera.depth_range
    pose = info["pose"]
    driven = 0.0
    steps = 0
    while True:
        corridor = moving_obstacle_in_corridor(env, sensor_range)
        label = int(expert.act(obs, deterministic=True)) if expert is not None else -1
        t0 = time.perf_counter()
        command = agent.act(obs, deterministic=True)
        latency = time.perf_counter() - t0
        value = float(agent.value(obs)) if has_value else math.nan  # after act: agents may reuse its forward pass
        planning = float(getattr(agent, "planning_time_s", math.nan))
        action = recorded_action(agent, command)
        obs, reward, term, trunc, info = env.step(command)
        if on_step is not None:
            on_step(env)
        steps += 1
        driven += math.hypot(info["pose"][0] - pose[0], info["pose"][1] - pose[1])
        pose = info["pose"]
        rec.record_step(time=info["sim_time"], x=pose[0], y=pose[1], yaw=pose[2], speed=info["speed"],
                        yaw_rate=info["yaw_rate"], cte=info["cte"], clearance=info["clearance"], action=action,
                        reward=reward, route_progress=info["route_progress"], expert_action=label, value=value,
                        decision_latency_s=latency, planning_latency_s=planning, obstacle_in_corridor=corridor)
        if term or trunc or (max_steps is not None and steps >= max_steps):
            break
    inst = env.instance
    end = "goal" if info["success"] else "collision" if info["collision"] else (
        "battery" if info["battery_out"] else "timeout")
    return rec.finish(
        success=info["success"], collision=info["collision"], timeout=end == "timeout",
        collision_kind=collision_category(info["collision_kind"]), route_length=inst.world.route_length,
        shortest_path_length=inst.world.route_length, path_length_driven=driven,
        scenario_id=inst.instance_id or "", suite=suite, split=split, seed=train_seed, algo=algo,
        extra={"end": end, "route_completion": info["route_completion"], "layout_kind": inst.spec.layout_kind,
               "env_seed": int(seed)},
    )


def evaluate(agent_factory: AgentFactory, suite: str, split: str, episodes: int | None = None, seed: int = 0,
             algo: str = "agent", expert_factory: AgentFactory | None = None, env_kwargs: dict[str, Any] | None = None,
             progress: bool = True, on_episode: Callable[[EpisodeTrace], None] | None = None,
             train_seed: int | None = None, max_steps: int | None = None) -> list[EpisodeTrace]:
    """Evaluate greedily on every instance of ``suite``/``split`` (the first ``episodes`` of them).

    Args:
        agent_factory: builds the agent for an env (called once per env; envs are built per run of
            instances sharing their ``env_kwargs``). A loaded policy is ``lambda env: agent``, the
            planner ``PlannerAgent``.
        suite: ``sim``, ``extreme``, ``robustness`` or ``urban`` (or ``NAME/GROUP``).
        split: ``train`` or ``test``.
        episodes: limit on the number of instances (in suite order).
        seed: seed of the env's noise stream: episode ``k`` resets with ``seed + k`` (the same noise
            for every agent), stored in ``trace.extra["env_seed"]``.
        algo: label stored in the records.
        expert_factory: optional expert labeller (e.g. the classical planner).
        env_kwargs: extra env options for every episode (e.g. ``width``/``height``).
        progress: show a progress bar.
        on_episode: called with each finished trace (e.g. to append it to a JSONL file).
        train_seed: the policy's training seed, stored in ``trace.seed``; ``None`` takes it from the
            agent's checkpoint metadata (:func:`training_seed`; 0 for agents without one).
        max_steps: cap on decisions per episode (``None``: the env's time limit only); a capped
            episode counts as a timeout.

    Returns:
        One trace per episode, in suite order.
    """
    specs = episode_specs(suite, split, episodes)
    traces: list[EpisodeTrace] = []
    bar = tqdm(total=len(specs), desc=f"evaluate {algo} on {suite}/{split}", unit="ep", disable=not progress)
    k = 0
    for kwargs, instances in _groups(specs):
        env = suite_env(instances, {**kwargs, **(env_kwargs or {})})
        try:
            agent = agent_factory(env)
            expert = expert_factory(env) if expert_factory is not None else None
            unit = training_seed(agent) if train_seed is None else int(train_seed)
            for _ in instances:
                trace = run_episode(env, agent, expert, algo, seed + k, suite, split, max_steps=max_steps,
                                    train_seed=unit)
                traces.append(trace)
                if on_episode is not None:
                    on_episode(trace)
                k += 1
                bar.update(1)
        finally:
            env.close()
    bar.close()
    return traces
