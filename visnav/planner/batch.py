"""One classical planner per instance of a batched simulator."""

from __future__ import annotations

import numpy as np

from visnav.planner.config import PlannerConfig
from visnav.planner.search import N_ACTIONS, ClassicalPlanner
from visnav.sim.simulator import BatchSimulator


class BatchPlanner:
    """A classical planner for every instance of a batched simulator (e.g. ``vector_env.sim``).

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

