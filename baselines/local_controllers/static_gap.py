"""Static gap danger ζ_static per grid cell: the optional global gap heuristic of ACO-DWA.

docs/algorithms.md §3.2 (flag ``global_gap_heuristic``): η'_ij = η_ij·(1 − κ·ζ_static(j)),
κ = 0.5, with ζ_static(j) ∈ [0, 1] the static danger of cell j, "obtained by running LOCAL step 3
at cell j on the static map" (Step 4: the ant enters a dense area). Reading implemented (simple
and documented): Step 3 counts obstacles inside the lidar's sensing range; on the static map the
number of shelf/wall cells within ``radius`` (the 3 m sensing range) of cell j measures how dense
its surroundings are, so

    ζ_static(j) = n_occ(j, radius) / max over free cells of n_occ,

cells beyond the map edge counting as occupied (walls). Aisle cells between two shelf blocks
score high, open cross-aisles low. The ACO then prefers routes through open areas.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from acodwa_env.errors import ConfigError
from acodwa_env.grid import OccupancyGrid


def static_gap_danger(grid: OccupancyGrid, radius: float = 3.0) -> NDArray[np.float64]:
    """ζ_static per cell, (height, width) in [0, 1] (0 on occupied cells).

    Raises:
        ConfigError: for a non-positive radius.
    """
    if not radius > 0:
        raise ConfigError(f"gap heuristic radius must be > 0, got {radius}")
    r = max(round(radius / grid.resolution), 1)
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    disk = (xx**2 + yy**2 <= r * r).astype(np.float64)
    occ = np.pad(grid.occupied.astype(np.float64), r, constant_values=1.0)
    count = ndimage.convolve(occ, disk, mode="constant", cval=1.0)[r:-r, r:-r]
    free = ~grid.occupied
    top = float(count[free].max()) if free.any() else 0.0
    zeta = np.where(free, count / top if top > 0 else 0.0, 0.0)
    return np.clip(zeta, 0.0, 1.0)


def gap_heuristic_weight(
    grid: OccupancyGrid, kappa: float = 0.5, radius: float = 3.0
) -> NDArray[np.float64]:
    """The factor 1 − κ·ζ_static(j) that multiplies η_j (``AntColonyPlanner.heuristic_weight``)."""
    if not 0 <= kappa <= 1:
        raise ConfigError(f"gap heuristic kappa must be in [0, 1], got {kappa}")
    return 1.0 - kappa * static_gap_danger(grid, radius)
