"""The :class:`Layout` record (loaders, writers, generator) and the ASCII cell characters.

ASCII maps (one character a cell, first line = top row): ``.`` free floor (``G`` and ``P`` are
free too), ``#`` shelf or wall (``@``, ``T``, ``O`` are accepted as well), ``S`` a free cell that
is a drop-off station (handling mode).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from acodwa_env.grid import OccupancyGrid

BLOCKED_CHARS = frozenset("#@TO")
FREE_CHARS = frozenset(".GPS")
STATION_CHAR = "S"


@dataclass(frozen=True, eq=False)
class Layout:
    """A warehouse floor plan.

    Attributes:
        name: layout name (packaged name or file stem).
        grid: the static occupancy grid.
        stations: drop-off station cells, (n, 2) int array of (ix, iy); may be empty.
    """

    name: str
    grid: OccupancyGrid
    stations: NDArray[np.int64]

    def pickup_cells(self) -> NDArray[np.int64]:
        """Free cells that face a shelf (4-adjacent to an occupied cell): pick-up points."""
        occ = self.grid.occupied
        pad = np.pad(occ, 1, constant_values=False)
        near = pad[:-2, 1:-1] | pad[2:, 1:-1] | pad[1:-1, :-2] | pad[1:-1, 2:]
        iy, ix = np.nonzero(near & ~occ)
        return np.stack([ix, iy], axis=1)
