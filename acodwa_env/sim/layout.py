"""Static geometry built from an occupancy grid: merged shelf boxes and boundary walls."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from acodwa_env.grid import OccupancyGrid

WALL_THICKNESS = 1.0
"""Thickness of the four boundary walls, m."""


def merge_rectangles(occupied: NDArray[np.bool_]) -> list[tuple[int, int, int, int]]:
    """Covers the occupied cells with few axis-aligned rectangles (greedy row-run merge).

    Each run of occupied cells in a row is extended upwards while the rows above hold exactly
    the same run. The rectangles do not overlap and cover every occupied cell once.

    Args:
        occupied: boolean array (height, width), ``[iy, ix]``.

    Returns:
        Rectangles as (ix0, iy0, ix1, iy1), inclusive cell bounds.
    """
    h, w = occupied.shape
    used = np.zeros_like(occupied, dtype=bool)
    rects: list[tuple[int, int, int, int]] = []
    for iy in range(h):
        ix = 0
        while ix < w:
            if not occupied[iy, ix] or used[iy, ix]:
                ix += 1
                continue
            ix1 = ix
            while ix1 + 1 < w and occupied[iy, ix1 + 1] and not used[iy, ix1 + 1]:
                ix1 += 1
            iy1 = iy
            while iy1 + 1 < h:
                row = occupied[iy1 + 1, ix : ix1 + 1] & ~used[iy1 + 1, ix : ix1 + 1]
                left_ok = ix == 0 or not (occupied[iy1 + 1, ix - 1] and not used[iy1 + 1, ix - 1])
                right_ok = ix1 == w - 1 or not (
                    occupied[iy1 + 1, ix1 + 1] and not used[iy1 + 1, ix1 + 1]
                )
                if row.all() and left_ok and right_ok:
                    iy1 += 1
                else:
                    break
            used[iy : iy1 + 1, ix : ix1 + 1] = True
            rects.append((ix, iy, ix1, iy1))
            ix = ix1 + 1
    return rects


def shelf_boxes(grid: OccupancyGrid) -> list[tuple[float, float, float, float]]:
    """World-frame boxes (x0, y0, x1, y1) of the shelves, one per merged rectangle."""
    r = grid.resolution
    ox, oy = grid.origin
    return [
        (ox + ix0 * r, oy + iy0 * r, ox + (ix1 + 1) * r, oy + (iy1 + 1) * r)
        for ix0, iy0, ix1, iy1 in merge_rectangles(grid.occupied)
    ]


def wall_boxes(
    grid: OccupancyGrid, thickness: float = WALL_THICKNESS
) -> list[tuple[float, float, float, float]]:
    """Four boxes just outside the map extent that close the site."""
    x0, y0, x1, y1 = grid.extent
    t = thickness
    return [
        (x0 - t, y0 - t, x1 + t, y0),
        (x0 - t, y1, x1 + t, y1 + t),
        (x0 - t, y0, x0, y1),
        (x1, y0, x1 + t, y1),
    ]
