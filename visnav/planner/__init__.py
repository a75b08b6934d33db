"""The classical planner: the paper's privileged "traditional method".

It reads the simulator's map and moving agents, plans a global cost-to-go path and picks each
discrete action by a dynamic-window search over forward-simulated action sequences. It learns
nothing; ``visnav evaluate --planner`` runs it as an agent.
"""

from visnav.planner.agent import BatchPlannerAgent, PlannerAgent
from visnav.planner.batch import BatchPlanner
from visnav.planner.config import LocalPlannerConfig, MapConfig, PlannerConfig
from visnav.planner.search import ClassicalPlanner, planning_time_stats

__all__ = [
    "BatchPlannerAgent",
    "BatchPlanner",
    "ClassicalPlanner",
    "LocalPlannerConfig",
    "MapConfig",
    "PlannerAgent",
    "PlannerConfig",
    "planning_time_stats",
]
