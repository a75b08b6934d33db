"""The classical planner as a batched agent of the evaluation loop (:mod:`visnav.eval.runner`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from visnav.eval.records import STRAIGHT
from visnav.planner import BatchPlanner, PlannerConfig


class BatchPlannerAgent:
    """One classical planner per instance of a native vector env, reading the env's simulator (privileged).

    Args:
        env: the vector env it drives (its ``sim``).
        config: planner parameters.

    Attributes:
        planning_times_s: (N,) compute time of each instance's last decision, seconds (NaN where it made none);
            the runner records it as ``planning_latency_s``.
    """

    def __init__(self, env: Any, config: PlannerConfig | None = None) -> None:
        self.env, self.config = env, config
        self.planner = BatchPlanner(config)
        self.planning_times_s = np.full(env.num_envs, np.nan)

    def reset(self) -> None:
        """Fresh planners, bound to the instances' worlds at the first decision (call after the env's reset)."""
        self.planner = BatchPlanner(self.config)

    def act_batch(self, obs: Any, active: np.ndarray) -> np.ndarray:
        """The planners' actions for the active instances (straight for the others, whose steps are not recorded)."""
        del obs
        actions = self.planner.actions(self.env.sim, active)
        self.planning_times_s = np.array([p.planning_time if on else np.nan
                                          for p, on in zip(self.planner.planners, active, strict=True)])
        return np.where(active, actions, STRAIGHT)
