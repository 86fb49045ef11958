"""The grid the fleet plans on: cells at least as large as a robot.

The coordinated fleet reserves one cell per robot, so a cell must hold the robot at any heading.
The paper site's 1 m cells do (the 0.7 x 0.5 m footprint turns within 0.43 m of its centre); the
generated warehouses have 0.5 m cells. There the fleet plans on blocks of ``f x f`` floor-plan
cells (f = 2 for 0.5 m), a block free when all its cells are. Of the ``f²`` ways to align the
blocks with the floor plan, the one with the most free blocks is used. Cells that the floor plan
has free but no free block covers (the half cell along a shelf face, say) are not planned
through; a robot whose start or goal lies there plans from or to the nearest free block
(:func:`nearest_free`) and drives the last stretch on its own.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from acodwa_env.grid import Cell, OccupancyGrid


def planning_grid(grid: OccupancyGrid, min_cell: float) -> OccupancyGrid:
    """``grid`` in blocks of at least ``min_cell`` metres (``grid`` itself if its cells are).

    Args:
        grid: the floor plan.
        min_cell: the smallest cell edge the fleet can plan with, m.

    Returns:
        The planning grid (its origin on the chosen block alignment).
    """
    f = max(1, math.ceil(min_cell / grid.resolution - 1e-9))
    if f == 1:
        return grid
    occ = np.asarray(grid.occupied, dtype=bool)
    best: tuple[int, int, NDArray[np.bool_]] | None = None
    for oy in range(f):
        for ox in range(f):
            part = occ[oy:, ox:]
            h, w = part.shape[0] // f, part.shape[1] // f
            blocks = np.asarray(part[: h * f, : w * f].reshape(h, f, w, f).any(axis=(1, 3)))
            if best is None or np.count_nonzero(~blocks) > np.count_nonzero(~best[2]):
                best = (ox, oy, blocks)
    assert best is not None
    ox, oy, blocks = best
    origin = (grid.origin[0] + ox * grid.resolution, grid.origin[1] + oy * grid.resolution)
    return OccupancyGrid(blocks, resolution=grid.resolution * f, origin=origin)


def nearest_free(grid: OccupancyGrid, x: float, y: float) -> Cell:
    """The free cell of ``grid`` whose centre is nearest to the point (x, y)."""
    cell = grid.world_to_cell(x, y)
    if grid.is_free(cell):
        return cell
    free = grid.free_cells()
    centres = grid.cells_to_world(free)
    k = int(np.argmin(np.hypot(centres[:, 0] - x, centres[:, 1] - y)))
    return int(free[k][0]), int(free[k][1])
