"""A* global planner: the optimal 8-connected reference path.

Algorithm: best-first search on f = g + h over free cells, with g the path cost so far and h the
octile distance to the goal (admissible and consistent for 8-connected moves of cost 1 and √2
without corner cutting), as in Hart, Nilsson and Raphael (1968). On the MovingAI warehouse
scenarios it reproduces the ``optimal_length`` column (Sturtevant 2012) to 1e-6.

The search itself is :meth:`acodwa_env.grid.OccupancyGrid.astar`; this module wraps it in the
:class:`~baselines.global_planners.base.GlobalPlanner` protocol so that A* is interchangeable with
ACO (eqs 11-13) and GA in evaluation, and serves as the L* of the SPL-style length ratio.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import PlanningError
from acodwa_env.grid import Cell, OccupancyGrid, reachable_flat
from acodwa_env.metrics import grid_turns
from baselines.global_planners.base import PlanResult, register_global_planner


def check_task(grid: OccupancyGrid, start: Cell, goal: Cell, nbr: NDArray[np.int64]) -> None:
    """Raises PlanningError if start or goal is blocked or the goal is unreachable."""
    for name, c in (("start", start), ("goal", goal)):
        if not grid.is_free(c):
            raise PlanningError(
                f"{name} cell {c} is blocked or outside the {grid.width}x{grid.height} grid; "
                "choose a free cell"
            )
    if not reachable_flat(nbr, start[1] * grid.width + start[0])[goal[1] * grid.width + goal[0]]:
        raise PlanningError(f"no path from {start} to {goal}: the goal is enclosed")


@register_global_planner("astar")
class AStarPlanner:
    """Optimal octile A* on the occupancy grid (no parameters).

    The ``rng`` argument of :meth:`plan` is accepted for protocol compatibility and unused: A* is
    deterministic.
    """

    def plan(
        self,
        grid: OccupancyGrid,
        start: Cell,
        goal: Cell,
        rng: np.random.Generator | None = None,
        *,
        iterations: int | None = None,
        heuristic_weight: NDArray[np.float64] | None = None,
    ) -> PlanResult:
        """Plans the shortest path.

        Args:
            grid: the static occupancy grid.
            start: start cell (ix, iy).
            goal: goal cell (ix, iy).
            rng: unused.
            iterations: unused (A* is exact: one search).
            heuristic_weight: unused (the octile heuristic keeps A* optimal).

        Returns:
            The plan; ``trace`` and ``mean_trace`` hold the single optimal length and
            ``info["turns"]`` the number of direction changes (docs/algorithms.md §4.3).

        Raises:
            PlanningError: if start or goal is blocked or the goal is unreachable.
        """
        t0 = time.perf_counter()
        path, length = grid.astar((int(start[0]), int(start[1])), (int(goal[0]), int(goal[1])))
        wall = time.perf_counter() - t0
        cells = np.asarray(path, dtype=np.int64).reshape(-1, 2)
        return PlanResult(
            cells=cells,
            points=grid.cells_to_world(cells),
            length=float(length),
            trace=np.array([length], dtype=np.float64),
            mean_trace=np.array([length], dtype=np.float64),
            iterations=1,
            wall_time=wall,
            info={"turns": grid_turns(cells), "convergence_iteration": 1},
        )
