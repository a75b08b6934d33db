"""The classical planner: the paper's "traditional method" and the expert of imitation labels.

It has privileged access to the simulator: the static map of the world and the current state
of every moving agent. Two layers (SPEC §5):

* **Global path** — a Dijkstra cost-to-go field from the goal over the robot-centre free space
  with a clearance-aware cost that prefers the robot's lane (the reference path) when it is
  free (:mod:`visnav.algos.planning.maps`). It is the shortest-cost path from every pose at
  once, so it is built once per world.
* **Local planner** — a dynamic-window search over the 6 discrete actions: every candidate
  sequence of actions is forward-simulated with the robot's wheel-lag/acceleration model and
  the agents' motion model (including their yielding to the robot), checked against the
  collision rules and scored on the cost-to-go at its end (:mod:`visnav.algos.planning.rollout`).
  The first action of the best sequence is the decision (receding horizon, 15 Hz).

It works from a :class:`~visnav.envs.nav_env.VisNavEnv` (``env.unwrapped``) or from a
:class:`~visnav.sim.simulator.BatchSimulator` plus an instance index (so a vector env can label
all its instances), and measures its wall-clock planning time per decision.
"""

from __future__ import annotations

import csv
import itertools
import json
import time
import weakref
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from visnav.algos.planning import rollout as RO
from visnav.algos.planning.maps import MapConfig, PlanningMap, build_planning_map, descend
from visnav.algos.planning.rollout import COST_COLS, STATE_COLS, choose, evaluate_sequences
from visnav.sim import kernels as K
from visnav.sim import world as W
from visnav.sim.robot import ACTION_STEER_DEG, BRAKE_ACTION, discrete_wheel_table
from visnav.sim.simulator import BatchSimulator

N_ACTIONS = 6


@dataclass(frozen=True)
class LocalPlannerConfig:
    """Dynamic-window search over the discrete actions.

    Attributes:
        horizon_s: simulated look-ahead of every candidate, seconds.
        first_steps: decision steps the first action of a candidate is held.
        second_steps: the lengths (decision steps) tried for a candidate's second action.
        creep_speed: below this speed (m/s) short repositioning candidates are added.
        agent_reach: moving agents farther than this (metres), or farther than they and the
            robot can close within the horizon, are ignored for the decision.
        contact_margin: extra obstacle clearance over the robot radius counted as contact.
        kerb_margin: extra kerb clearance over the robot radius counted as contact.
        proximity_margin: extra distance over the sustained-proximity rule's 0.5 m.
        proximity_time_margin: the sustained-proximity rule fires this much earlier.
        collision_cost: cost of a predicted rule violation (scaled up to 2× when it is
            immediate, so unavoidable violations are put off as long as possible).
        success_bonus: reward (negative cost) for reaching the goal within the horizon.
        soft_dynamic: moving-agent clearance below which a quadratic cost applies, metres.
        dynamic_weight: weight of that cost per second.
        soft_static: static-obstacle clearance below which a quadratic cost applies.
        static_weight: weight of that cost per second.
        soft_kerb: kerb clearance below which a quadratic cost applies.
        kerb_weight: weight of that cost per second.
        heading_weight: cost of ending a candidate heading away from the global path.
        blocking_cost: cost of ending a candidate stopped in the yield zone of an agent in front
            (the agent waits for the robot, which cannot reverse: a deadlock).
        goal_margin: the goal counts as reached this much inside its radius.
        trap_cost: cost of ending a candidate in a trap: a pose from which no escape
            continuation (pure pursuit, or a hard turn then pursuit) keeps clear of kerbs and
            static obstacles. The robot cannot reverse or turn in place (its minimum turn radius
            is ≈ 0.6 m and both wheels accelerate alike from a stop), so a stop facing a kerb
            steeply is for ever.
        escape_s: how long every escape continuation is simulated, seconds.
        escape_turns: ``(action, seconds)`` hard turns tried before pursuit in the escape
            continuations (pure pursuit alone is tried first).
        switch_cost: cost of changing the action from the previous decision (stability).
        steer_cost: cost per 30° of steering of the first action.
        warm_start: add the previous decision's plan, shifted by one step, to the candidates.
            With ``switch_cost`` 0 and no warm start a decision depends on the current state only
            (no hysteresis), which is what an imitation label should be.
        continuation_temperature: how :attr:`ClassicalPlanner.last_action_costs` prices a first action
            from the candidates that start with it: 0 = the cheapest (what the planner drives, since it
            will go on with its own best continuation); > 0 = their soft minimum at this temperature
            (cost units), ``m − T·log(mean(exp(−(c − m) / T)))``, the cost under a Boltzmann choice among
            the continuations (a soft Bellman backup). It prices a first action that only an exact
            follow-up rescues above one that many follow-ups keep safe, which is what an imitation label
            for a learner that does not plan ahead should say. The planner's own decisions do not change.
        agent_fov_deg: moving agents are considered only while some part of them lies within this
            horizontal angle centred on the robot's heading (≥ 360 = all of them, the privileged planner).
            The forward camera's 90° is what a reactive camera policy sees: with it the planner's
            decisions depend only on agents the learner could see, for labels a camera policy can fit.
            Occlusion is not modelled.
        agent_motion: predict the moving agents along their tracks at their speeds (the privileged
            planner). False: they are predicted to stand where they are (speed 0), which is all one
            camera frame shows of them; a diagnostic of what a single-frame policy can know.
    """

    horizon_s: float = 2.67
    first_steps: int = 2
    second_steps: tuple[int, ...] = (4, 10)
    creep_speed: float = 0.3
    agent_reach: float = 14.0
    contact_margin: float = 0.06
    kerb_margin: float = 0.07
    proximity_margin: float = 0.08
    proximity_time_margin: float = 0.15
    collision_cost: float = 1000.0
    success_bonus: float = 500.0
    soft_dynamic: float = 1.0
    dynamic_weight: float = 20.0
    soft_static: float = 0.75
    static_weight: float = 20.0
    soft_kerb: float = 0.45
    kerb_weight: float = 20.0
    heading_weight: float = 3.0
    blocking_cost: float = 30.0
    goal_margin: float = 0.05
    trap_cost: float = 300.0
    escape_s: float = 2.0
    escape_turns: tuple[tuple[int, float], ...] = ((3, 0.4), (4, 0.4), (3, 0.8), (4, 0.8))
    switch_cost: float = 0.05
    steer_cost: float = 0.02
    warm_start: bool = True
    continuation_temperature: float = 0.0
    agent_fov_deg: float = 360.0
    agent_motion: bool = True

    def __post_init__(self) -> None:
        if not self.continuation_temperature >= 0.0:
            raise ValueError(f"continuation_temperature must be >= 0, got {self.continuation_temperature}")
        if not self.agent_fov_deg > 0.0:
            raise ValueError(f"agent_fov_deg must be > 0, got {self.agent_fov_deg}")

    def cost_vector(self) -> np.ndarray:
        """The parameter vector of :func:`~visnav.algos.planning.rollout.evaluate_sequences`."""
        p = np.zeros(COST_COLS)
        p[RO.C_CONTACT_MARGIN] = self.contact_margin
        p[RO.C_KERB_MARGIN] = self.kerb_margin
        p[RO.C_PROX_MARGIN] = self.proximity_margin
        p[RO.C_PROX_TIME_MARGIN] = self.proximity_time_margin
        p[RO.C_COLLISION] = self.collision_cost
        p[RO.C_SUCCESS] = self.success_bonus
        p[RO.C_SOFT_DYN] = self.soft_dynamic
        p[RO.C_W_DYN] = self.dynamic_weight
        p[RO.C_SOFT_STATIC] = self.soft_static
        p[RO.C_W_STATIC] = self.static_weight
        p[RO.C_SOFT_KERB] = self.soft_kerb
        p[RO.C_W_KERB] = self.kerb_weight
        p[RO.C_W_HEADING] = self.heading_weight
        p[RO.C_GOAL_MARGIN] = self.goal_margin
        p[RO.C_BLOCKING] = self.blocking_cost
        p[RO.C_TRAP] = self.trap_cost
        return p

    def escape_sequences(self, decision_hz: float) -> tuple[np.ndarray, np.ndarray]:
        """``(codes, steps)``, (E, 2) int64: the escape continuations of the recoverability check."""
        total = max(2, int(round(self.escape_s * decision_hz)))
        rows = [((RO.PURSUIT, RO.PURSUIT), (total, 0))]
        for action, seconds in self.escape_turns:
            k = min(max(1, int(round(seconds * decision_hz))), total - 1)
            rows.append(((action, RO.PURSUIT), (k, total - k)))
        return (np.array([r[0] for r in rows], dtype=np.int64), np.array([r[1] for r in rows], dtype=np.int64))


@dataclass(frozen=True)
class PlannerConfig:
    """Attributes:
        map: cost model of the global cost-to-go field.
        local: the local planner's search and costs.
    """

    map: MapConfig = field(default_factory=MapConfig)
    local: LocalPlannerConfig = field(default_factory=LocalPlannerConfig)

    def memoryless(self) -> PlannerConfig:
        """The same planner without hysteresis (no switch cost, no warm-started plan)."""
        return replace(self, local=replace(self.local, switch_cost=0.0, warm_start=False))


@dataclass(frozen=True)
class DecisionSnapshot:
    """A decision's inputs (:meth:`ClassicalPlanner.snapshot`), to price other continuations later.

    Attributes:
        state: (STATE_COLS,) the robot's rollout state.
        agents, dynamics: the moving agents the decision considered.
        standing: whether the robot stood (creep candidates).
        prev_action: the action its switch cost compared against.
        world, planning_map, params, goal: the episode's world, its planning map, cost parameters and goal.
    """

    state: np.ndarray
    agents: np.ndarray
    dynamics: np.ndarray
    standing: bool
    prev_action: int
    world: W.World
    planning_map: PlanningMap
    params: np.ndarray
    goal: np.ndarray


class _MapCache:
    """Planning maps of recently seen worlds (worlds repeat: fixed seeds, suites, resets)."""

    def __init__(self, capacity: int = 32) -> None:
        self.capacity = capacity
        self._items: dict[int, tuple[weakref.ref, MapConfig, PlanningMap]] = {}

    def get(self, world: W.World, cfg: MapConfig) -> PlanningMap:
        key = id(world)
        hit = self._items.get(key)
        if hit is not None and hit[0]() is world and hit[1] == cfg:
            return hit[2]
        pmap = build_planning_map(world, cfg)
        if len(self._items) >= self.capacity:
            self._items.pop(next(iter(self._items)))
        self._items[key] = (weakref.ref(world), cfg, pmap)
        return pmap


MAP_CACHE = _MapCache()


def _simulator_of(target: Any, index: int) -> tuple[BatchSimulator, int]:
    """``(simulator, instance index)`` of a BatchSimulator, a VisNavEnv or a wrapped env."""
    if isinstance(target, BatchSimulator):
        return target, index
    env = getattr(target, "unwrapped", target)
    sim = getattr(env, "sim", None)
    if not isinstance(sim, BatchSimulator):
        raise TypeError(f"the planner needs a VisNavEnv or a BatchSimulator, got {type(target).__name__}")
    return sim, index


def candidate_sequences(horizon_steps: int, first_steps: int = 2, second_steps: tuple[int, ...] = (4, 10),
                        creep: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The local planner's candidates: three segments each (codes, decision steps).

    * every first action (held ``first_steps``), then every second action (held each of
      ``second_steps``), then pure pursuit of the global path to the end of the horizon;
    * every first action, then pure pursuit on the path or one lane to its left (overtaking,
      evading oncoming traffic), the latter also after a left turn;
    * every first action, then braking to a stop (waiting for an agent to pass);
    * with ``creep`` (used while the robot stands), every first and second driving action,
      then braking: short repositioning moves, e.g. out of a waiting agent's way.

    Returns:
        ``(codes, steps)``, both (C, 3) int64; every row's steps sum to ``horizon_steps``.
    """
    first = max(1, min(first_steps, horizon_steps - 2))
    rows: list[tuple[tuple[int, int, int], tuple[int, int, int]]] = []
    for a0, a1, k1 in itertools.product(range(N_ACTIONS), range(N_ACTIONS), second_steps):
        k1 = min(k1, horizon_steps - first - 1)
        rows.append(((a0, a1, RO.PURSUIT), (first, k1, horizon_steps - first - k1)))
    rest = horizon_steps - first
    for a0 in range(N_ACTIONS):
        rows.append(((a0, RO.PURSUIT, RO.PURSUIT), (first, rest, 0)))
        rows.append(((a0, RO.PURSUIT_LEFT, RO.PURSUIT_LEFT), (first, rest, 0)))
        rows.append(((a0, BRAKE_ACTION, BRAKE_ACTION), (first, rest, 0)))
        for a1 in (1, 3):
            k1 = min(second_steps[0], rest - 1)
            rows.append(((a0, a1, RO.PURSUIT_LEFT), (first, k1, rest - k1)))
    if creep:
        for a0, a1, k1 in itertools.product(range(BRAKE_ACTION), range(BRAKE_ACTION), second_steps):
            k1 = min(k1, rest - 1)
            rows.append(((a0, a1, BRAKE_ACTION), (first, k1, rest - k1)))
    codes = np.array([r[0] for r in rows], dtype=np.int64)
    steps = np.array([r[1] for r in rows], dtype=np.int64)
    return codes, steps


class ClassicalPlanner:
    """Global cost-to-go + dynamic-window local planner over the 6 discrete actions.

    Args:
        config: planner parameters.

    Attributes:
        planning_time: wall-clock seconds of the last decision.
        planning_times: wall-clock seconds of every decision since construction.
        map_time: wall-clock seconds spent building the last planning map (not part of a
            decision; cached per world).
        last_costs: costs of the candidates at the last decision.
        last_action_costs: (6,) the cost of each first action at the last decision: its cheapest
            candidate's (the chosen action's is exact; the others are lower bounds where the trap check did
            not reach them), or their soft minimum (``continuation_temperature``). Their softmax gives
            imitation targets that rank every action, not just the best.
    """

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        self.planning_time = 0.0
        self.planning_times: list[float] = []
        self.map_time = 0.0
        self.last_costs = np.zeros(0)
        self.last_action_costs = np.full(N_ACTIONS, np.inf)
        self._sim: BatchSimulator | None = None
        self._index = 0
        self._horizon_s = self.config.local.horizon_s
        self._world: W.World | None = None
        self._map: PlanningMap | None = None
        self._prev_action = 0
        self._last_steps = -1.0
        self._params = self.config.local.cost_vector()
        self._state = np.zeros(STATE_COLS)
        self._cost = np.zeros(0)
        self._hit = np.zeros(0)
        self._trapped = np.zeros(0)
        self._end = np.zeros((0, STATE_COLS + 1))
        self._escape = (np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2), dtype=np.int64))
        self._wheel_table = np.zeros((N_ACTIONS, 2))
        self._candidates: dict[bool, tuple[np.ndarray, np.ndarray]] = {}
        self._plan: tuple[np.ndarray, np.ndarray] | None = None
        self._decision: tuple[np.ndarray, np.ndarray, bool, int] | None = None
        self._continuations: dict[tuple[int, int, bool], tuple[np.ndarray, np.ndarray]] = {}
        self._horizon_steps = 0

    # -- binding -----------------------------------------------------------------------------
    def reset(self, target: Any, index: int = 0) -> None:
        """Bind to an env (``env.unwrapped`` or any wrapper) or a simulator instance and prepare
        the current world's planning map. Call at episode start (``act`` also notices a new
        episode or world by itself)."""
        self._sim, self._index = _simulator_of(target, index)
        sim = self._sim
        self._wheel_table = discrete_wheel_table(sim.robot_cfg.v_ref)
        horizon_steps = max(3, int(round(self.config.local.horizon_s * sim.robot_cfg.decision_hz)))
        self._horizon_s = horizon_steps / sim.robot_cfg.decision_hz
        local = self.config.local
        self._candidates = {}
        for creep in (False, True):
            codes, steps = candidate_sequences(horizon_steps, local.first_steps, local.second_steps, creep)
            # the last row is the previous decision's plan, shifted by one step (warm start)
            self._candidates[creep] = (np.concatenate([codes, codes[:1]]), np.concatenate([steps, steps[:1]]))
        n_max = len(self._candidates[True][0])
        self._cost = np.zeros(n_max)
        self._hit = np.zeros(n_max)
        self._trapped = np.zeros(n_max)
        self._end = np.zeros((n_max, STATE_COLS + 1))
        self._escape = local.escape_sequences(sim.robot_cfg.decision_hz)
        self._horizon_steps = horizon_steps
        self._continuations = {}
        self._start_episode()

    def _cost_params(self, sim: BatchSimulator) -> np.ndarray:
        params = self.config.local.cost_vector()
        table = self._wheel_table
        for action, col in ((1, RO.C_KAPPA_15), (3, RO.C_KAPPA_30)):
            vl, vr = table[action]
            params[col] = abs((vr - vl) / sim.robot_cfg.track_width) / max(0.5 * (vl + vr), 1e-9)
        params[RO.C_PURSUIT_OFFSET] = float(sim.worlds.road_hw[self._index, 0]) or 1.2
        return params

    def _start_episode(self) -> None:
        sim = self._sim
        world = sim.worlds.worlds[self._index]
        if world is None:
            raise RuntimeError("the simulator instance has no world loaded (reset the env first)")
        t0 = time.perf_counter()
        self._map = MAP_CACHE.get(world, self.config.map)
        self.map_time = time.perf_counter() - t0
        self._world = world
        self._params = self._cost_params(sim)
        self._prev_action = 0
        self._plan = None
        self._last_steps = float(sim.robot[self._index, K.R_STEPS])

    def _ensure_episode(self, target: Any, index: int | None) -> None:
        if target is not None:
            sim, idx = _simulator_of(target, self._index if index is None else index)
            if sim is not self._sim or idx != self._index:
                self.reset(sim, idx)
                return
        elif index is not None and index != self._index:
            self.reset(self._sim, index)
            return
        if self._sim is None:
            raise RuntimeError("call reset(env) or pass the env to act()")
        steps = float(self._sim.robot[self._index, K.R_STEPS])
        if self._sim.worlds.worlds[self._index] is not self._world or steps < self._last_steps:
            self._start_episode()

    # -- decisions ---------------------------------------------------------------------------
    def act(self, target: Any = None, index: int | None = None) -> int:
        """The planner's discrete action (0–5) for the current state of the bound instance.

        Args:
            target: optionally the env or simulator (rebinds when it differs).
            index: instance index when ``target`` is a simulator.
        """
        self._ensure_episode(target, index)
        t0 = time.perf_counter()
        action = self._decide()
        self.planning_time = time.perf_counter() - t0
        self.planning_times.append(self.planning_time)
        self._prev_action = action
        self._last_steps = float(self._sim.robot[self._index, K.R_STEPS])
        return action

    def _decide(self) -> int:
        sim, i, pmap, cfg = self._sim, self._index, self._map, self.config.local
        robot = sim.robot[i]
        state = self._state
        state[RO.S_X], state[RO.S_Y], state[RO.S_YAW] = robot[K.R_X], robot[K.R_Y], robot[K.R_YAW]
        state[RO.S_VL], state[RO.S_VR] = robot[K.R_VL], robot[K.R_VR]
        state[RO.S_T], state[RO.S_TICKS], state[RO.S_STEPS] = robot[K.R_T], robot[K.R_TICKS], robot[K.R_STEPS]
        state[RO.S_PROX] = robot[K.R_PROX]
        agents, dyn = self._nearby_agents(robot[K.R_X], robot[K.R_Y])
        standing = abs(robot[K.R_VL] + robot[K.R_VR]) < 2.0 * cfg.creep_speed
        self._decision = (agents, dyn, bool(standing), self._prev_action)
        sequences, segments = self._candidates[bool(standing)]
        n_cand = len(sequences)
        shifted = _shift_plan(self._plan) if self._plan is not None else None
        if shifted is None:
            sequences[-1], segments[-1] = sequences[0], segments[0]
        else:
            sequences[-1], segments[-1] = shifted
        first = sequences[:, 0].copy()
        if first[-1] >= N_ACTIONS:  # the shifted plan continues with pure pursuit
            offset = self._params[RO.C_PURSUIT_OFFSET] if first[-1] == RO.PURSUIT_LEFT else 0.0
            first[-1] = RO.pursuit_action(pmap.lookahead, pmap.cost_origin[0], pmap.cost_origin[1], pmap.cost_cell,
                                          robot[K.R_X], robot[K.R_Y], robot[K.R_YAW], offset,
                                          self._params[RO.C_KAPPA_15], self._params[RO.C_KAPPA_30])
        wb = sim.worlds
        total, best = self._price(
            state, sequences, segments, first, agents, dyn, wb.tracks[i], wb.track_n[i], pmap, wb.goal[i],
            self._params, self._prev_action, self._cost[:n_cand], self._hit[:n_cand], self._trapped[:n_cand],
            self._end[:n_cand])
        self.last_costs = total
        self.last_action_costs[:] = action_costs_of(first, total, cfg.continuation_temperature)
        self._plan = (sequences[best].copy(), segments[best].copy())
        if first[best] != sequences[best, 0] or not cfg.warm_start:
            self._plan = None  # a pursuit segment is re-planned from scratch
        return int(first[best])

    def snapshot(self) -> DecisionSnapshot:
        """What :meth:`continuation_cost` needs of the last decision's state, kept after the simulator
        moves on (also past the end of the episode)."""
        if self._decision is None:
            raise RuntimeError("call act() first")
        agents, dyn, standing, prev_action = self._decision
        return DecisionSnapshot(self._state.copy(), agents, dyn, standing, prev_action, self._world, self._map,
                                self._params, self._sim.worlds.goal[self._index].copy())

    def continuation_cost(self, actions: Sequence[int], snapshot: DecisionSnapshot | None = None) -> float:
        """The cost of driving ``actions`` (one per decision step) from a decision's state, then the best of
        the planner's usual continuations (the same candidates, costs and recoverability check as a decision
        whose first segment is this prefix).

        It prices a first action by what an agent other than the planner does next: ``[a] * k`` is ``a``
        held k steps (a learner that puts off a correction), the actions a learner actually drove after
        that state give its cost under the learner's own continuation (AggreVaTe's cost-to-go of the
        learner, with the planner taking over after the prefix).

        Args:
            actions: the prefix, first action first (values 0–5); cut to the horizon less 2 steps.
            snapshot: the decision (:meth:`snapshot`); None = the last one, before the simulator steps.
        """
        snap = self.snapshot() if snapshot is None else snapshot
        prefix = np.asarray(actions, dtype=np.int64).reshape(-1)
        if prefix.size == 0 or prefix.min() < 0 or prefix.max() >= N_ACTIONS:
            raise ValueError(f"actions must be a non-empty sequence of values in 0..{N_ACTIONS - 1}, got {prefix}")
        sim, i, cfg = self._sim, self._index, self.config.local
        prefix = prefix[: max(1, self._horizon_steps - 2)]
        key = (int(prefix[0]), len(prefix), snap.standing)
        if key not in self._continuations:
            codes, steps = candidate_sequences(self._horizon_steps, len(prefix), cfg.second_steps, snap.standing)
            keep = codes[:, 0] == prefix[0]
            self._continuations[key] = (codes[keep, 1:], steps[keep, 1:])
        tail_codes, tail_steps = self._continuations[key]
        n = len(tail_codes)
        sequences = np.concatenate([np.broadcast_to(prefix, (n, len(prefix))), tail_codes], axis=1)
        segments = np.concatenate([np.ones((n, len(prefix)), dtype=np.int64), tail_steps], axis=1)
        wb = sim.worlds
        if wb.worlds[i] is snap.world:
            tracks, track_n = wb.tracks[i], wb.track_n[i]
        else:  # the episode has ended since: rebuild the agents' tracks of that world
            tracks, track_n = W.track_table(snap.world)
        total, best = self._price(
            snap.state, sequences, segments, np.full(n, prefix[0]), snap.agents, snap.dynamics, tracks, track_n,
            snap.planning_map, snap.goal, snap.params, snap.prev_action, np.zeros(n), np.zeros(n), np.zeros(n),
            np.zeros((n, STATE_COLS + 1)))
        return float(total[best])

    def _price(self, state: np.ndarray, sequences: np.ndarray, segments: np.ndarray, first: np.ndarray,
               agents: np.ndarray, dyn: np.ndarray, tracks: np.ndarray, track_n: np.ndarray, pmap: PlanningMap,
               goal: np.ndarray, params: np.ndarray, prev_action: int, cost: np.ndarray, hit: np.ndarray,
               trapped: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, int]:
        """``(total, best)``: every candidate's cost from ``state`` (forward simulation, then the switch and
        steering terms of its ``first`` action against ``prev_action``, then the recoverability check) and
        the index of the cheapest. ``cost``/``hit``/``trapped``/``end`` are the (C,) / (C, ·) work arrays."""
        sim, cfg = self._sim, self.config.local
        evaluate_sequences(
            state, sim.phys, self._wheel_table, sequences, segments, agents, dyn, len(agents), tracks, track_n,
            pmap.kerb_clearance, pmap.static_clearance, pmap.origin[0], pmap.origin[1], pmap.cell, pmap.cost_to_go,
            pmap.cost_origin[0], pmap.cost_origin[1], pmap.cost_cell, pmap.lookahead, goal, params, cost, hit, end,
        )
        total = cost + cfg.switch_cost * (first != prev_action)
        total += cfg.steer_cost * np.abs(ACTION_STEER_DEG[first]) / 30.0
        best = int(choose(total, end, sim.phys, self._wheel_table, self._escape[0], self._escape[1],
                          pmap.kerb_clearance, pmap.static_clearance, pmap.origin[0], pmap.origin[1], pmap.cell,
                          pmap.lookahead, pmap.cost_origin[0], pmap.cost_origin[1], pmap.cost_cell, goal, params,
                          trapped))
        return total, best

    def _nearby_agents(self, x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
        wb, i = self._sim.worlds, self._index
        n = int(wb.obs_n[i])
        obs = wb.obstacles[i, :n]
        dyn = wb.dynamics[i, :n]
        # an agent matters when it can come within reach during the horizon
        reach = self._horizon_s * (self._sim.robot_cfg.v_ref + np.abs(dyn[:, W.DYN_SPEED])) + obs[:, W.OBS_HL] + 1.5
        dx, dy = obs[:, W.OBS_X] - x, obs[:, W.OBS_Y] - y
        dist = np.hypot(dx, dy)
        near = dist < np.minimum(reach, self.config.local.agent_reach)
        keep = (dyn[:, W.DYN_MODE] != W.MODE_STATIC) & (obs[:, W.OBS_ACTIVE] != 0) & (obs[:, W.OBS_COLLIDES] != 0)
        keep &= near
        fov = self.config.local.agent_fov_deg
        if fov < 360.0:
            yaw = self._sim.robot[self._index, K.R_YAW]
            bearing = np.abs((np.arctan2(dy, dx) - yaw + np.pi) % (2.0 * np.pi) - np.pi)
            # the agent's angular half-extent, from its bounding radius (inside it: always seen)
            radius = np.hypot(obs[:, W.OBS_HL], obs[:, W.OBS_HW])
            half_extent = np.arcsin(np.clip(radius / np.maximum(dist, 1e-9), 0.0, 1.0))
            keep &= bearing - half_extent <= np.radians(0.5 * fov)
        dyn = np.ascontiguousarray(dyn[keep])
        if not self.config.local.agent_motion:
            dyn[:, W.DYN_SPEED] = 0.0
        return np.ascontiguousarray(obs[keep]), dyn

    # -- introspection -----------------------------------------------------------------------
    @property
    def planning_map(self) -> PlanningMap | None:
        """The current world's planning map."""
        return self._map

    def is_trap(self, x: float, y: float, yaw: float, vl: float = 0.0, vr: float = 0.0) -> bool:
        """Whether the pose ``(x, y, yaw)`` with wheel speeds ``(vl, vr)`` is a trap: no escape
        continuation of the recoverability check keeps clear of kerbs and static obstacles."""
        if self._map is None:
            raise RuntimeError("call reset(env) first")
        pmap, r = self._map, self._sim.robot[self._index]
        return not RO.escape_exists(
            x, y, yaw, vl, vr, 0.0, float(r[K.R_TICKS]), float(r[K.R_STEPS]), self._sim.phys, self._wheel_table,
            self._escape[0], self._escape[1], pmap.kerb_clearance, pmap.static_clearance, pmap.origin[0],
            pmap.origin[1], pmap.cell, pmap.lookahead, pmap.cost_origin[0], pmap.cost_origin[1], pmap.cost_cell,
            np.asarray(self._map.goal, dtype=np.float64), self._params)

    def global_path(self) -> np.ndarray:
        """(K, 2) global path from the robot's current position to the goal."""
        if self._map is None:
            raise RuntimeError("call reset(env) first")
        r = self._sim.robot[self._index]
        return descend(self._map, float(r[K.R_X]), float(r[K.R_Y]))

    def planning_time_stats(self) -> dict[str, float]:
        """Median and p95 of the per-decision planning time in milliseconds."""
        return planning_time_stats(self.planning_times)


def action_costs_of(first: np.ndarray, total: np.ndarray, temperature: float = 0.0) -> np.ndarray:
    """(6,) the cost of each first action over the candidates that start with it (inf where none does).

    Args:
        first: (C,) every candidate's first action.
        total: (C,) its cost.
        temperature: 0 = the cheapest candidate's cost; > 0 = the soft minimum
            (:attr:`LocalPlannerConfig.continuation_temperature`).
    """
    costs = np.full(N_ACTIONS, np.inf)
    np.minimum.at(costs, first, total)
    if temperature <= 0.0:
        return costs
    for action in np.flatnonzero(np.isfinite(costs)):
        excess = total[first == action] - costs[action]
        costs[action] -= temperature * np.log(np.mean(np.exp(-excess / temperature)))
    return costs


def _shift_plan(plan: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """The plan one decision step later: its first segment one step shorter, the horizon's last
    segment one step longer (``None`` when nothing of it is left to follow)."""
    codes, steps = plan[0].copy(), plan[1].copy()
    steps[0] -= 1
    while steps[0] <= 0:
        if steps.sum() <= 0:
            return None
        codes[:-1], steps[:-1] = codes[1:].copy(), steps[1:].copy()
        steps[-1] = 0
    last = int(np.nonzero(steps)[0][-1])
    steps[last] += 1
    return codes, steps


def planning_time_stats(times: list[float] | np.ndarray) -> dict[str, float]:
    """``{"planning_time_ms_median", "planning_time_ms_p95", "planning_time_ms_max"}``."""
    if len(times) == 0:
        return {"planning_time_ms_median": float("nan"), "planning_time_ms_p95": float("nan"),
                "planning_time_ms_max": float("nan")}
    ms = np.asarray(times) * 1e3
    return {"planning_time_ms_median": float(np.median(ms)), "planning_time_ms_p95": float(np.percentile(ms, 95)),
            "planning_time_ms_max": float(ms.max())}


_EXPERTS: dict[int, tuple[weakref.ref, ClassicalPlanner]] = {}


def expert_action(env: Any) -> int:
    """The classical planner's action for ``env``'s current state (one planner per env, kept
    between calls so its per-episode state and map cache are reused)."""
    sim, _ = _simulator_of(env, 0)
    hit = _EXPERTS.get(id(sim))
    if hit is None or hit[0]() is not sim:
        planner = ClassicalPlanner()
        planner.reset(sim, 0)
        _EXPERTS[id(sim)] = (weakref.ref(sim), planner)
        for key in [k for k, (ref, _) in _EXPERTS.items() if ref() is None]:
            del _EXPERTS[key]
    else:
        planner = hit[1]
    return planner.act(sim, 0)


class BatchExpert:
    """Expert labels for every instance of a batched simulator (e.g. ``vector_env.sim``).

    Args:
        config: planner parameters shared by the per-instance planners.
    """

    n_actions = N_ACTIONS
    """Width of :meth:`action_costs` (the discrete actions)."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config
        self._planners: list[ClassicalPlanner] = []

    def actions(self, sim: BatchSimulator, mask: np.ndarray | None = None) -> np.ndarray:
        """(N,) int64 planner actions (−1 where ``mask`` is false)."""
        while len(self._planners) < sim.n:
            planner = ClassicalPlanner(self.config)
            planner.reset(sim, len(self._planners))
            self._planners.append(planner)
        out = np.full(sim.n, -1, dtype=np.int64)
        for i in range(sim.n):
            if mask is None or mask[i]:
                out[i] = self._planners[i].act(sim, i)
        return out

    def action_costs(self) -> np.ndarray:
        """(N, 6) every instance's :attr:`ClassicalPlanner.last_action_costs` of its last decision."""
        return np.stack([p.last_action_costs for p in self._planners])

    @property
    def planners(self) -> list[ClassicalPlanner]:
        """The per-instance planners (instance i's is ``planners[i]``)."""
        return self._planners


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
    """The classical planner behind the agent interface of SPEC §8 (``reset``, ``act``).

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
