"""Global planners on the occupancy grid: A*, ACO (eqs 11-13) and GA."""

from baselines.global_planners.aco import AntColonyPlanner, aco_reference
from baselines.global_planners.astar import AStarPlanner
from baselines.global_planners.base import (
    GLOBAL_PLANNERS,
    GlobalPlanner,
    PlanResult,
    make_global_planner,
    register_global_planner,
)
from baselines.global_planners.ga import GeneticPlanner

__all__ = [
    "GLOBAL_PLANNERS",
    "AStarPlanner",
    "AntColonyPlanner",
    "GeneticPlanner",
    "GlobalPlanner",
    "PlanResult",
    "aco_reference",
    "make_global_planner",
    "register_global_planner",
]
