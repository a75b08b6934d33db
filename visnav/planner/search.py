"""The classical planner's decisions: a global cost-to-go path and a dynamic-window local search.

It has privileged access to the simulator: the static map of the world and the current state
of every moving agent. Two layers:

* **Global path** — a Dijkstra cost-to-go field from the goal over the robot-centre free space
  with a clearance-aware cost that prefers the robot's lane (the reference path) when it is
  free (:mod:`visnav.planner.maps`). It is the shortest-cost path from every pose at once, so it
  is built once per world.
* **Local planner** — a dynamic-window search over the 6 discrete actions: every candidate
  sequence of actions is forward-simulated with the robot's wheel-lag/acceleration model and
  the agents' motion model (including their yielding to the robot), checked against the
  collision rules and scored on the cost-to-go at its end (:mod:`visnav.planner.rollout`).
  The first action of the best sequence is the decision (receding horizon, 15 Hz).

It works from a :class:`~visnav.envs.nav_env.VisNavEnv` (``env.unwrapped``) or from a
:class:`~visnav.sim.simulator.BatchSimulator` plus an instance index (so a vector env can be
driven instance by instance), and measures its wall-clock planning time per decision.
"""

from __future__ import annotations

import itertools
import time
import weakref
from typing import Any

import numpy as np

from visnav.planner import rollout as RO
from visnav.planner.config import PlannerConfig
from visnav.planner.maps import MapConfig, PlanningMap, build_planning_map, descend
from visnav.planner.rollout import STATE_COLS, choose, evaluate_sequences
from visnav.sim import kernels as K
from visnav.sim import world as W
from visnav.sim.robot import ACTION_STEER_DEG, BRAKE_ACTION, discrete_wheel_table
from visnav.sim.simulator import BatchSimulator

N_ACTIONS = 6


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
            not reach them). It ranks every action, not just the chosen one.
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
        goal, cost, end = wb.goal[i], self._cost[:n_cand], self._end[:n_cand]
        evaluate_sequences(
            state, sim.phys, self._wheel_table, sequences, segments, agents, dyn, len(agents), wb.tracks[i],
            wb.track_n[i], pmap.kerb_clearance, pmap.static_clearance, pmap.origin[0], pmap.origin[1], pmap.cell,
            pmap.cost_to_go, pmap.cost_origin[0], pmap.cost_origin[1], pmap.cost_cell, pmap.lookahead, goal,
            self._params, cost, self._hit[:n_cand], end,
        )
        total = cost + cfg.switch_cost * (first != self._prev_action)
        total += cfg.steer_cost * np.abs(ACTION_STEER_DEG[first]) / 30.0
        best = int(choose(total, end, sim.phys, self._wheel_table, self._escape[0], self._escape[1],
                          pmap.kerb_clearance, pmap.static_clearance, pmap.origin[0], pmap.origin[1], pmap.cell,
                          pmap.lookahead, pmap.cost_origin[0], pmap.cost_origin[1], pmap.cost_cell, goal,
                          self._params, self._trapped[:n_cand]))
        self.last_costs = total
        self.last_action_costs[:] = action_costs_of(first, total)
        self._plan = (sequences[best].copy(), segments[best].copy())
        if first[best] != sequences[best, 0] or not cfg.warm_start:
            self._plan = None  # a pursuit segment is re-planned from scratch
        return int(first[best])

    def _nearby_agents(self, x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
        """The moving agents (obstacle rows, motion rows) that can reach the robot within the horizon."""
        wb, i = self._sim.worlds, self._index
        n = int(wb.obs_n[i])
        obs = wb.obstacles[i, :n]
        dyn = wb.dynamics[i, :n]
        # an agent matters when it can come within reach during the horizon
        reach = self._horizon_s * (self._sim.robot_cfg.v_ref + np.abs(dyn[:, W.DYN_SPEED])) + obs[:, W.OBS_HL] + 1.5
        near = np.hypot(obs[:, W.OBS_X] - x, obs[:, W.OBS_Y] - y) < np.minimum(reach, self.config.local.agent_reach)
        keep = (dyn[:, W.DYN_MODE] != W.MODE_STATIC) & (obs[:, W.OBS_ACTIVE] != 0) & (obs[:, W.OBS_COLLIDES] != 0)
        keep &= near
        return np.ascontiguousarray(obs[keep]), np.ascontiguousarray(dyn[keep])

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


def action_costs_of(first: np.ndarray, total: np.ndarray) -> np.ndarray:
    """(6,) the cost of each first action: its cheapest candidate's (inf where no candidate starts with it).

    Args:
        first: (C,) every candidate's first action.
        total: (C,) its cost.
    """
    costs = np.full(N_ACTIONS, np.inf)
    np.minimum.at(costs, first, total)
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
