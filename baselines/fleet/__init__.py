"""Fleet coordination: space-time planning with reservations (docs/planners.md, "Fleet")."""

from baselines.fleet.prioritized import FleetTask, PrioritizedPlanner, find_conflicts
from baselines.fleet.space_time import ReservationTable, space_time_astar

__all__ = [
    "FleetTask",
    "PrioritizedPlanner",
    "ReservationTable",
    "find_conflicts",
    "space_time_astar",
]
