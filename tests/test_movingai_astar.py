"""A* against the MovingAI warehouse scenarios (Sturtevant 2012): optimal_length to 1e-6."""

from __future__ import annotations

import numpy as np
import pytest

from acodwa_env.geometry import path_length
from acodwa_env.grid import OccupancyGrid
from acodwa_env.layouts import load_layout, load_movingai_scen, packaged_file, read_movingai_map
from baselines.global_planners import AStarPlanner
from baselines.global_planners.postprocess import validate_grid_path

CASES = [
    ("warehouse-10-20-10-2-1", "warehouse-10-20-10-2-1-random-1"),
    ("warehouse-10-20-10-2-2", "warehouse-10-20-10-2-2-even-1"),
]


@pytest.mark.parametrize(("map_name", "scen_name"), CASES)
def test_astar_reproduces_scen_optimal_length(map_name: str, scen_name: str) -> None:
    layout = read_movingai_map(packaged_file(f"{map_name}.map"), resolution=1.0)
    tasks = load_movingai_scen(packaged_file(f"{scen_name}.scen"), layout)[:60]
    assert len(tasks) >= 50
    planner = AStarPlanner()
    for task in tasks:
        result = planner.plan(layout.grid, task.start, task.goal)
        assert abs(result.length - task.optimal_length) < 1e-6, task
        validate_grid_path(layout.grid, result.cells)
        assert path_length(result.cells) == pytest.approx(result.length, abs=1e-9)


def test_astar_cold_and_warm_grids_plan_the_same_path() -> None:
    """The adjacency cache changes the cost of a plan, never the plan.

    Its cost (cold and warm, on the paper grid) is measured by
    ``benchmarks/bench_global_planners.py``, not asserted here: timings belong to benchmarks.
    """
    grid = load_layout("paper_30x30").grid
    warm = AStarPlanner().plan(grid, (0, 0), (29, 29), np.random.default_rng(0))
    for _ in range(2):
        fresh = OccupancyGrid(grid.occupied)  # cold: the adjacency cache is rebuilt
        cold = AStarPlanner().plan(fresh, (0, 0), (29, 29), np.random.default_rng(0))
        np.testing.assert_array_equal(cold.cells, warm.cells)
        assert cold.length == warm.length
