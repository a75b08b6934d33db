"""The classical planner behind the agent interface (``reset``, ``act``)."""

from __future__ import annotations

from typing import Any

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
