"""The one evaluation loop: greedy episodes on a vector env, one episode per instance, recorded as traces.

Every evaluation in visnav goes through :func:`run_batch`: training-time evaluation and ``visnav debias``
(:class:`Evaluator`), ``visnav evaluate``, ``visnav reproduce`` and ``visnav demo`` (:func:`evaluate`).

Seeds: scenario ``k`` of a selection (the ``k``-th instance of a suite selection, or instance ``k`` of a
procedural env) is reset with seed ``seed + k`` whatever batch it runs in, so one policy gets one figure
wherever it is evaluated. Instances whose env options differ (suite groups with their own noise or robot
speed) run in separate batches.

Agents. A *batched* agent has ``reset()`` (called once after the batch's reset) and
``act_batch(obs, active)`` taking the vector env's observation (every array with a leading instance axis)
and returning one command per instance (``active`` marks the instances still in their evaluated episode;
the commands of the others are stepped but never recorded). Optionally ``value_batch(obs)`` (the critic
in the env's reward units, after ``act_batch`` on the same observation) and ``planning_times_s`` (the
planner's compute time per instance of the last ``act_batch``). A *per-observation* agent has
``reset()`` and ``act(obs, deterministic=True)`` for one instance's observation, optionally ``value(obs)``
and ``planning_time_s``; :func:`evaluate` gives it a vector env of one instance per episode, so it may
keep per-episode state or read the env it was built for. Either kind may be continuous-control
(``continuous = True`` with ``discrete_action(command) -> int``, the discrete action recorded for the
metrics). Agents are built per env by an *agent factory* ``factory(env) -> agent`` (a loaded policy is
``lambda env: agent``); an *expert* (same signature, e.g. the classical planner) labels every step with
its own action for the accuracy and recall metrics.

Records: on visnav's native vector env every episode becomes an :class:`~visnav.eval.records.EpisodeTrace`.
``trace.seed`` is the evaluated policy's **training** seed (the unit of the statistics, see
:mod:`visnav.eval.records`); the episode's reset seed is ``trace.extra["env_seed"]``. Other Gymnasium envs
(e.g. CartPole in training-time evaluation) give each episode's return, length and success flag only.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any, Protocol

import numpy as np
from gymnasium.vector import VectorEnv
from tqdm import tqdm

from visnav.algos.envs import finished_episodes, is_visnav, make_vector_env, resolve_env_id
from visnav.envs.core import step_info
from visnav.envs.vector import VisNavVectorEnv
from visnav.eval.records import UNKNOWN_EXPERT_ACTION, EpisodeTrace, TraceRecorder
from visnav.sim import world as W
from visnav.sim.geometry import to_frame
from visnav.sim.suite import SUITE_ALIASES, SUITE_NAMES, SuiteInstance, get_suite, select_instances

EVAL_SEED = 1_000_000
"""Default first reset seed of every evaluation (the training-time evaluation's ``eval_seed`` default)."""

SUITE_ENV = "VisNav-Suite-v0"
STATIC_COLLISIONS = {"box", "cone", "barrier", "wall", "parked_vehicle", "tunnel"}
CORRIDOR_MARGIN = 0.6  # metres beyond the moving agent's half-width: half a lane


class Agent(Protocol):
    """A per-observation agent (see the module docstring for the optional members)."""

    def reset(self) -> None: ...

    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> int | np.ndarray: ...


class BatchAgent(Protocol):
    """A batched agent (see the module docstring for the optional members)."""

    def reset(self) -> None: ...

    def act_batch(self, obs: Any, active: np.ndarray) -> np.ndarray: ...


AgentFactory = Callable[[VectorEnv], Agent | BatchAgent]


class ActAgent:
    """A batched action function (batched observation → commands) as a batched agent."""

    def __init__(self, act: Callable[[Any], np.ndarray]) -> None:
        self.act = act

    def reset(self) -> None:
        """Nothing to reset: the function has no memory."""

    def act_batch(self, obs: Any, active: np.ndarray) -> np.ndarray:
        """``act(obs)`` for every instance."""
        del active
        return np.asarray(self.act(obs))


@dataclass
class Episode:
    """The first episode of one instance of a batch.

    Attributes:
        index: the scenario's position ``k`` in the selection.
        env_seed: the seed its instance was reset with (``seed + k``).
        episode_return: sum of its rewards.
        length: its decisions.
        success: whether it reached the goal; ``None`` when the env reports no success flag.
        trace: its record (visnav's native vector env only).
    """

    index: int
    env_seed: int
    episode_return: float
    length: int
    success: bool | None
    trace: EpisodeTrace | None = None


@dataclass(frozen=True)
class TraceLabels:
    """What :func:`run_batch` writes into every trace besides the episode itself."""

    suite: str = ""
    split: str = ""
    algo: str = "agent"
    train_seed: int = 0


def collision_category(kind: str | None) -> str | None:
    """Map the env's collision kind to the metric categories (pedestrian, vehicle, static, kerb)."""
    if kind is None:
        return None
    return "static" if kind in STATIC_COLLISIONS else kind


def moving_obstacle_in_corridor(sim: Any, index: int, sensor_range: float) -> bool:
    """A moving agent ahead of robot ``index``, within sensor range, in its lane corridor."""
    n = int(sim.worlds.obs_n[index])
    if n == 0:
        return False
    obs = sim.worlds.obstacles[index, :n]
    moving = (sim.worlds.dynamics[index, :n, W.DYN_MODE] != W.MODE_STATIC) & (obs[:, W.OBS_ACTIVE] > 0)
    if not moving.any():
        return False
    ahead, side = to_frame(obs[moving, W.OBS_X], obs[moving, W.OBS_Y], *sim.robot[index, :3])
    half = obs[moving, W.OBS_HW] + CORRIDOR_MARGIN
    return bool(np.any((ahead > 0) & (ahead < sensor_range) & (np.abs(side) < half)))


def recorded_action(agent: Any, command: Any) -> int:
    """The discrete action (0..5) recorded for one instance's command.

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


def is_batched(agent: Any) -> bool:
    """Whether ``agent`` acts on a whole batch (``act_batch``) rather than on one observation."""
    return callable(getattr(agent, "act_batch", None))


# --------------------------------------------------------------------------- one decision per instance


@dataclass
class _Decisions:
    """One step's commands of every instance and what is recorded about them (entries of inactive ones unused)."""

    commands: np.ndarray
    actions: np.ndarray
    latency: np.ndarray
    value: np.ndarray
    planning: np.ndarray


def _row(obs: Any, i: int) -> Any:
    return {k: v[i] for k, v in obs.items()} if isinstance(obs, Mapping) else obs[i]


def _decide(agent: Any, obs: Any, active: np.ndarray, record: bool = True) -> _Decisions:
    """The agent's commands for every instance (per-observation agents are asked for the active ones only);
    with ``record``, also the recorded action, latency, value and planning time of each active one."""
    n = len(active)
    idx = np.flatnonzero(active)
    value = np.full(n, math.nan)
    planning = np.full(n, math.nan)
    latency = np.full(n, math.nan)
    if is_batched(agent):
        t0 = time.perf_counter()
        commands = np.asarray(agent.act_batch(obs, active))
        latency[:] = (time.perf_counter() - t0) / n  # the batch's compute time, shared by its decisions
        if record and callable(getattr(agent, "value_batch", None)):
            value[:] = agent.value_batch(obs)
        if getattr(agent, "planning_times_s", None) is not None:
            planning[:] = agent.planning_times_s
    else:
        has_value = record and callable(getattr(agent, "value", None))
        picked = []
        for i in idx:
            row = _row(obs, i)
            t0 = time.perf_counter()
            picked.append(agent.act(row, deterministic=True))
            latency[i] = time.perf_counter() - t0
            if has_value:  # after act: agents may reuse its forward pass
                value[i] = float(agent.value(row))
            planning[i] = float(getattr(agent, "planning_time_s", math.nan))
        # finished instances still step (the vector env resets them itself); any valid command does
        filler = [picked[0]] * n
        for i, command in zip(idx, picked, strict=True):
            filler[i] = command
        commands = np.stack([np.asarray(c) for c in filler])
    actions = np.full(n, UNKNOWN_EXPERT_ACTION, dtype=np.int64)
    for i in idx if record else ():
        actions[i] = recorded_action(agent, commands[i])
    return _Decisions(commands, actions, latency, value, planning)


# --------------------------------------------------------------------------- the loop


class _Recorder:
    """Per-step records of every instance of a native visnav vector env."""

    def __init__(self, env: VisNavVectorEnv, seeds: Sequence[int], labels: TraceLabels) -> None:
        self.env, self.seeds, self.labels = env, list(seeds), labels
        n = env.num_envs
        self.instances = list(env.instances)  # the autoreset replaces env.instances[i] when i ends
        self.recorders = [TraceRecorder() for _ in range(n)]
        self.pose = [tuple(env.sim.robot[i, :2]) for i in range(n)]
        self.driven = np.zeros(n)
        self.range = env.cfg.camera.depth_range

    def corridor(self, active: np.ndarray) -> np.ndarray:
        out = np.zeros(len(active), dtype=bool)
        for i in np.flatnonzero(active):
            out[i] = moving_obstacle_in_corridor(self.env.sim, int(i), self.range)
        return out

    def info(self, i: int, info: dict[str, Any], done: bool) -> dict[str, Any]:
        """Instance ``i``'s step info (from ``final_info`` when it ended: the sim already holds its next episode)."""
        if done:
            return info["final_info"][i]
        sim = self.env.sim
        return step_info(sim.quant[i], sim.terms[i], sim.robot[i])

    def record(self, i: int, step: dict[str, Any], reward: float, decisions: _Decisions, label: int,
               corridor: bool) -> None:
        x, y, yaw = step["pose"]
        self.driven[i] += math.hypot(x - self.pose[i][0], y - self.pose[i][1])
        self.pose[i] = (x, y)
        self.recorders[i].record_step(
            time=step["sim_time"], x=x, y=y, yaw=yaw, speed=step["speed"], yaw_rate=step["yaw_rate"],
            cte=step["cte"], clearance=step["obstacle_clearance"], action=int(decisions.actions[i]), reward=reward,
            route_progress=step["route_progress"], expert_action=label, value=decisions.value[i],
            decision_latency_s=decisions.latency[i], planning_latency_s=decisions.planning[i],
            obstacle_in_corridor=corridor)

    def finish(self, i: int, step: dict[str, Any]) -> EpisodeTrace:
        inst, lab = self.instances[i], self.labels
        end = "goal" if step["success"] else "collision" if step["collision"] else (
            "battery" if step["battery_out"] else "timeout")
        return self.recorders[i].finish(
            success=step["success"], collision=step["collision"], timeout=end == "timeout",
            collision_kind=collision_category(step["collision_kind"]), route_length=inst.world.route_length,
            shortest_path_length=inst.world.route_length, path_length_driven=float(self.driven[i]),
            scenario_id=inst.instance_id or "", suite=lab.suite, split=lab.split, seed=lab.train_seed, algo=lab.algo,
            extra={"end": end, "route_completion": step["route_completion"], "layout_kind": inst.spec.layout_kind,
                   "env_seed": int(self.seeds[i])})


def run_batch(env: VectorEnv, agent: Any, seeds: Sequence[int], instances: Sequence[int] | None = None, *,
              expert: Any = None, max_steps: int | None = None, labels: TraceLabels | None = None,
              on_step: Callable[[VectorEnv], None] | None = None,
              on_done: Callable[[Episode], None] | None = None, record: bool = True) -> list[Episode]:
    """Drives the first episode of every instance of ``env`` greedily and records it.

    Args:
        env: a same-step-autoreset vector env (:func:`visnav.algos.envs.make_vector_env`); on visnav's
            native one every episode is recorded as a trace.
        agent: a batched or per-observation agent (see the module docstring).
        seeds: instance ``i`` is reset with ``seeds[i]`` (its scenario draw and sensor-noise stream).
        instances: suite envs only: instance ``i`` plays the ``instances[i]``-th scenario of the env's selection.
        expert: optional labeller (an agent of either kind) whose action is recorded as ``expert_action``.
        max_steps: cap on decisions (``None``: the env's own limits); a capped episode is a timeout.
        labels: what the traces carry besides the episode (suite, split, algo, training seed).
        on_step: called with the env after the reset and after every step (e.g. to render frames).
        on_done: called with each episode as it ends (e.g. to advance a progress bar).
        record: build the traces (visnav's native vector env); without, only each episode's outcome, return
            and length (faster; the agent's commands need no recorded discrete action then).

    Returns:
        One :class:`Episode` per instance, in instance order (``index`` is ``instances[i]``, else ``i``).
    """
    n = env.num_envs
    if len(seeds) != n:
        raise ValueError(f"expected {n} seeds, got {len(seeds)}")
    options = {"instances": [int(k) for k in instances]} if instances is not None else None
    obs, _ = env.reset(seed=[int(s) for s in seeds], options=options)
    agent.reset()
    if expert is not None:
        expert.reset()
    if on_step is not None:
        on_step(env)
    visnav = isinstance(env, VisNavVectorEnv)
    recorder = _Recorder(env, seeds, labels or TraceLabels()) if visnav and record else None
    indices = list(instances) if instances is not None else list(range(n))
    active = np.ones(n, dtype=bool)
    returns = np.zeros(n)
    episodes: dict[int, Episode] = {}
    steps = 0
    while active.any():
        corridor = recorder.corridor(active) if recorder is not None else None
        labelled = _decide(expert, obs, active).actions if expert is not None and recorder is not None else None
        decisions = _decide(agent, obs, active, recorder is not None)
        obs, reward, terminated, truncated, info = env.step(decisions.commands)
        steps += 1
        if on_step is not None:
            on_step(env)
        done = np.asarray(terminated) | np.asarray(truncated)
        flags = {i: success for i, _, _, success in finished_episodes(info)}
        capped = max_steps is not None and steps >= max_steps
        for i in np.flatnonzero(active):
            returns[i] += float(reward[i])
            # a visnav episode cut at max_steps is a timeout: not a success
            trace, success = None, flags.get(int(i), False if visnav and not done[i] else None)
            if recorder is not None:
                step = recorder.info(i, info, bool(done[i]))
                label = int(labelled[i]) if labelled is not None else UNKNOWN_EXPERT_ACTION
                recorder.record(i, step, float(reward[i]), decisions, label, bool(corridor[i]))
                if done[i] or capped:
                    trace = recorder.finish(i, step)
                    success = trace.success
            if done[i] or capped:
                active[i] = False
                episodes[i] = Episode(indices[i], int(seeds[i]), float(returns[i]), steps, success, trace)
                if on_done is not None:
                    on_done(episodes[i])
    return [episodes[i] for i in range(n)]


# --------------------------------------------------------------------------- suite selections


@dataclass
class Batch:
    """Scenarios of a suite selection that share their env options (one vector env)."""

    env_kwargs: dict[str, Any]
    indices: list[int]


def suite_batches(instances: Sequence[SuiteInstance], count: int, env_kwargs: Mapping[str, Any] | None = None
                  ) -> list[Batch]:
    """The first ``count`` scenarios of a selection (wrapping around it), in runs that share env options.

    A scenario's options are its own (its group's noise or robot speed) overlaid with ``env_kwargs``.
    """
    batches: list[Batch] = []
    key = None
    for k in range(count):
        kwargs = {**instances[k % len(instances)].env_kwargs, **(env_kwargs or {})}
        this = json.dumps(kwargs, sort_keys=True, default=str)
        if this != key:
            batches.append(Batch(kwargs, []))
            key = this
        batches[-1].indices.append(k)
    return batches


def scenario_seeds(selection: str, split: str, indices: Sequence[int], seed: int) -> list[int]:
    """The reset seeds of scenarios ``indices`` of a suite selection (``SUITE``, ``SUITE/GROUP`` or an id).

    A scenario of a group gets ``seed`` plus its place in the whole suite split, so evaluating the group
    and evaluating the whole suite run it as the same episode; otherwise scenario ``k`` gets ``seed + k``
    (for a whole suite that is the same rule).
    """
    head = selection.partition("/")[0]
    if head == selection or not (head in SUITE_NAMES or head in SUITE_ALIASES):
        return [seed + k for k in indices]
    chosen = select_instances(selection, split)
    place = {si.id: k for k, si in enumerate(select_instances(head, split))}
    return [seed + place[chosen[k % len(chosen)].id] for k in indices]


def suite_vector_env(selection: str, split: str, num_envs: int, env_kwargs: Mapping[str, Any] | None = None,
                     render_mode: str | None = None) -> VisNavVectorEnv:
    """A native vector env of ``num_envs`` instances over a suite selection (``SUITE``, ``SUITE/GROUP`` or an id).

    Its ``reset(options={"instances": [k, ...]})`` starts each instance on the ``k``-th scenario of the selection.
    """
    kwargs = {k: v for k, v in (env_kwargs or {}).items() if k not in ("suite", "split")}
    return VisNavVectorEnv(num_envs, layout="suite", render_mode=render_mode, suite=selection, split=split, **kwargs)


def _suite_runs(factory: AgentFactory, expert_factory: AgentFactory | None, selection: str, split: str,
                batch: Batch) -> Iterator[tuple[VisNavVectorEnv, Any, Any, list[int]]]:
    """``(env, agent, expert, scenario indices)`` for one batch: a batched agent and expert get one vector env
    for all of it; otherwise each scenario gets its own vector env of one (built and closed in turn)."""
    env = suite_vector_env(selection, split, len(batch.indices), batch.env_kwargs)
    try:
        agent = factory(env)
        expert = expert_factory(env) if expert_factory is not None else None
        if is_batched(agent) and (expert is None or is_batched(expert)):
            yield env, agent, expert, batch.indices
            return
    finally:
        env.close()
    for k in batch.indices:
        env = suite_vector_env(selection, split, 1, batch.env_kwargs)
        try:
            yield env, factory(env), expert_factory(env) if expert_factory is not None else None, [k]
        finally:
            env.close()


def evaluate(agent_factory: AgentFactory, suite: str, split: str, episodes: int | None = None,
             seed: int = EVAL_SEED, algo: str = "agent", expert_factory: AgentFactory | None = None,
             env_kwargs: dict[str, Any] | None = None, progress: bool = True,
             on_episode: Callable[[EpisodeTrace], None] | None = None, train_seed: int | None = None,
             max_steps: int | None = None) -> list[EpisodeTrace]:
    """Evaluate greedily on every instance of ``suite``/``split`` (the first ``episodes`` of them).

    Args:
        agent_factory: builds the agent for a vector env (see the module docstring: a batched agent drives
            each run of scenarios sharing their env options in one env; a per-observation agent gets one env
            per scenario). The factory may be called once more than there are envs, to learn the agent's kind.
        suite: ``sim``, ``extreme``, ``robustness`` or ``urban`` (or ``NAME/GROUP``).
        split: ``train`` or ``test``.
        episodes: limit on the number of instances (in suite order).
        seed: the first reset seed; a scenario's own is :func:`scenario_seeds`' (the same noise for every agent
            and every batch), stored in ``trace.extra["env_seed"]``.
        algo: label stored in the records.
        expert_factory: optional expert labeller (e.g. :class:`visnav.planner.BatchPlannerAgent`).
        env_kwargs: extra env options for every episode (e.g. ``width``/``height``).
        progress: show a progress bar.
        on_episode: called with each trace, in suite order, once its batch is done (e.g. to append it to a
            JSONL file).
        train_seed: the policy's training seed, stored in ``trace.seed``; ``None`` takes it from the
            agent's checkpoint metadata (:func:`training_seed`; 0 for agents without one).
        max_steps: cap on decisions per episode (``None``: the env's time limit only); a capped
            episode counts as a timeout.

    Returns:
        One trace per episode, in suite order.

    Raises:
        ValueError: ``episodes`` is below 1.
    """
    if episodes is not None and episodes < 1:
        raise ValueError(f"episodes: must be at least 1, got {episodes}")
    instances = get_suite(suite, split)
    count = len(instances) if episodes is None else min(episodes, len(instances))
    traces: list[EpisodeTrace] = []
    bar = tqdm(total=count, desc=f"evaluate {algo} on {suite}/{split}", unit="ep", disable=not progress)
    for batch in suite_batches(instances, count, env_kwargs):
        for env, agent, expert, indices in _suite_runs(agent_factory, expert_factory, suite, split, batch):
            unit = training_seed(agent) if train_seed is None else int(train_seed)
            labels = TraceLabels(suite, split, algo, unit)
            seeds = scenario_seeds(suite, split, indices, seed)
            done = run_batch(env, agent, seeds, indices, expert=expert, max_steps=max_steps,
                             labels=labels, on_done=lambda _: bar.update(1))
            for ep in done:
                traces.append(ep.trace)
                if on_episode is not None:
                    on_episode(ep.trace)
    bar.close()
    return traces


# --------------------------------------------------------------------------- training-time evaluation


class Evaluator:
    """Greedy evaluation of an action function on ``episodes`` held-out scenarios, envs kept between calls.

    Scenario ``k`` is reset with ``seed + k`` (a suite group's scenarios as :func:`scenario_seeds` says). On
    the suite env it is the ``k``-th scenario of ``env_kwargs["suite"]`` / ``["split"]`` (wrapping around the
    selection), with its group's env options, exactly as :func:`evaluate` runs it; on another visnav env
    instance ``k`` draws its scenario from its seed; both run on the native vector env and record traces.
    Other Gymnasium envs run on :func:`~visnav.algos.envs.make_vector_env` (``vectorization``) and give
    returns and lengths only.

    Args:
        env_id: env to evaluate on.
        env_kwargs: its options (e.g. the suite's ``split: test``).
        episodes: number of scenarios (one episode each).
        seed: reset seed of scenario 0.
        vectorization: for non-visnav envs, as :func:`~visnav.algos.envs.make_vector_env`.
        max_steps: cap on decisions per episode (a safety net for envs without a time limit).
    """

    def __init__(self, env_id: str, env_kwargs: Mapping[str, Any], episodes: int, seed: int = EVAL_SEED,
                 vectorization: str = "auto", max_steps: int | None = 100_000) -> None:
        self.env_id = resolve_env_id(env_id)
        self.env_kwargs, self.episodes, self.seed, self.max_steps = dict(env_kwargs), episodes, seed, max_steps
        self.vectorization = vectorization
        self._envs: list[tuple[VectorEnv, list[int] | None, list[int]]] = []

    def _build(self) -> list[tuple[VectorEnv, list[int] | None, list[int]]]:
        """``(env, scenario indices or None, reset seeds)`` per batch."""
        kwargs = dict(self.env_kwargs)
        if self.env_id == SUITE_ENV:
            selection, split = kwargs.pop("suite", "train_test"), kwargs.pop("split", "train")
            batches = suite_batches(select_instances(selection, split), self.episodes, kwargs)
            return [(suite_vector_env(selection, split, len(b.indices), b.env_kwargs), b.indices,
                     scenario_seeds(selection, split, b.indices, self.seed)) for b in batches]
        mode = "native" if is_visnav(self.env_id) else self.vectorization  # native: the records need the sim
        return [(make_vector_env(self.env_id, self.episodes, kwargs, mode), None,
                 [self.seed + k for k in range(self.episodes)])]

    def run(self, agent: Any, record: bool = False) -> list[Episode]:
        """Every scenario's episode under ``agent`` (either kind, see the module docstring), in scenario order;
        with ``record``, with its trace (visnav envs)."""
        if not self._envs:
            self._envs = self._build()
        out: list[Episode] = []
        for env, indices, seeds in self._envs:
            out += run_batch(env, agent, seeds, indices, max_steps=self.max_steps, record=record)
        return out

    def __call__(self, act: Callable[[Any], np.ndarray]) -> dict[str, float]:
        """Evaluates ``act`` (batched observation → commands).

        Returns:
            ``success_rate`` (in %, NaN when the env reports no success flag), ``episodic_return``,
            ``episodic_length`` (means over the scenarios).
        """
        return summarize(self.run(ActAgent(act)))

    def close(self) -> None:
        """Closes the envs."""
        for env, _, _ in self._envs:
            env.close()
        self._envs = []


def training_evaluator(cfg: Any) -> Callable[[dict[str, Any]], Evaluator]:
    """The evaluator factory :class:`visnav.algos.run.Run` calls with its evaluation env's options: ``cfg``'s
    ``eval_episodes`` scenarios from ``eval_seed`` on (a :class:`~visnav.algos.config.CommonConfig`)."""
    return partial(Evaluator, cfg.env_id, episodes=cfg.eval_episodes, seed=cfg.eval_seed,
                   vectorization=cfg.vectorization)


def summarize(episodes: Sequence[Episode]) -> dict[str, float]:
    """``success_rate`` (percent of the episodes with a success flag: the scale of every rate in visnav,
    ``nsr`` included; NaN without any), ``episodic_return`` and ``episodic_length`` (means)."""
    flags = [e.success for e in episodes if e.success is not None]
    return {
        "success_rate": 100.0 * float(np.mean(flags)) if flags else math.nan,
        "episodic_return": float(np.mean([e.episode_return for e in episodes])) if episodes else math.nan,
        "episodic_length": float(np.mean([e.length for e in episodes])) if episodes else math.nan,
    }
