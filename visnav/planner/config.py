"""Settings of the classical planner: the global cost-to-go field and the local search."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from visnav.planner import rollout as RO
from visnav.planner.maps import MapConfig
from visnav.planner.rollout import COST_COLS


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
            (no hysteresis).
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

    def cost_vector(self) -> np.ndarray:
        """The parameter vector of :func:`~visnav.planner.rollout.evaluate_sequences`."""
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
    """The classical planner's settings.

    Attributes:
        map: cost model of the global cost-to-go field.
        local: the local planner's search and costs.
    """

    map: MapConfig = field(default_factory=MapConfig)
    local: LocalPlannerConfig = field(default_factory=LocalPlannerConfig)

