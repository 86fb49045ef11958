"""Local planners: DWA (eqs 14-18), its critics, the ACO-DWA weights (eqs 19-22), the tracker."""

from baselines.local_controllers.aco_weights import GapPheromoneWeights
from baselines.local_controllers.critics import CRITICS, register_critic
from baselines.local_controllers.dwa import Decision, DynamicWindowController
from baselines.local_controllers.tracker import PurePursuitTracker

__all__ = [
    "CRITICS",
    "Decision",
    "DynamicWindowController",
    "GapPheromoneWeights",
    "PurePursuitTracker",
    "register_critic",
]
