"""The classical planner behind the agent interfaces of the evaluation loop: per env (``reset``, ``act``) and
per batch of a native vector env (``reset``, ``act_batch``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from visnav.planner.batch import BatchPlanner
from visnav.planner.config import PlannerConfig
from visnav.planner.search import ClassicalPlanner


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


class BatchPlannerAgent:
    """One classical planner per instance of a native vector env, reading the env's simulator (privileged).

    Args:
        env: the vector env it drives (its ``sim``).
        config: planner parameters.

    Attributes:
        planning_times_s: (N,) compute time of each instance's last decision, seconds (NaN where it made none);
            the evaluation loop records it as ``planning_latency_s``.
    """

    IDLE_ACTION = 0
    """What instances that are no longer recorded are given (straight; their steps are discarded)."""

    def __init__(self, env: Any, config: PlannerConfig | None = None) -> None:
        self.env, self.config = env, config
        self.planner = BatchPlanner(config)
        self.planning_times_s = np.full(env.num_envs, np.nan)

    def reset(self) -> None:
        """Fresh planners, bound to the instances' worlds at the first decision (call after the env's reset)."""
        self.planner = BatchPlanner(self.config)

    def act_batch(self, obs: Any, active: np.ndarray) -> np.ndarray:
        """The planners' actions for the ``active`` instances."""
        del obs
        actions = self.planner.actions(self.env.sim, active)
        self.planning_times_s = np.array([p.planning_time if on else np.nan
                                          for p, on in zip(self.planner.planners, active, strict=True)])
        return np.where(active, actions, self.IDLE_ACTION)
