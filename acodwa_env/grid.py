"""Occupancy grid of a warehouse floor plan: transforms, inflation, A*, distance field.

This is the static floor plan a planner may use (a real warehouse has a map). Cells are indexed
``(ix, iy)`` with ``ix`` the column from the left and ``iy`` the row from the **bottom**, so that
cell centres map to world coordinates with x right and y up::

    x = origin_x + (ix + 0.5) * resolution,   y = origin_y + (iy + 0.5) * resolution

The boolean array ``occupied`` is indexed ``occupied[iy, ix]``. Moves are 8-connected without
corner cutting (a diagonal move needs both orthogonal neighbours free), costs 1 and √2 per cell,
the octile convention of the MovingAI benchmarks (Sturtevant 2012).
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from acodwa_env.errors import LayoutError, PlanningError

Cell = tuple[int, int]
SQRT2 = math.sqrt(2.0)
#: The 8 moves (dx, dy) and their costs in cells.
MOVES: tuple[tuple[int, int, float], ...] = (
    (1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
    (1, 1, SQRT2), (1, -1, SQRT2), (-1, 1, SQRT2), (-1, -1, SQRT2),
)  # fmt: skip


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A static occupancy grid with world<->cell transforms.

    Attributes:
        occupied: boolean array (height, width), True where a shelf or wall is.
        resolution: cell edge length in metres.
        origin: world (x, y) of the lower-left corner of cell (0, 0), metres.
    """

    occupied: NDArray[np.bool_]
    resolution: float = 1.0
    origin: tuple[float, float] = (0.0, 0.0)
    _neighbours: dict[Cell, list[tuple[Cell, float]]] = field(
        default_factory=dict, repr=False, compare=False
    )
    _tables: dict[bool, NDArray[np.int64]] = field(default_factory=dict, repr=False, compare=False)
    _adjacency: list[list[tuple[int, float]]] = field(
        default_factory=list, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied, dtype=bool)
        if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
            raise LayoutError(
                f"occupancy grid must be a non-empty 2-D array, got shape {occ.shape}; "
                "pass an array of shape (height, width)"
            )
        if not (self.resolution > 0 and math.isfinite(self.resolution)):
            raise LayoutError(
                f"grid resolution must be a positive number of metres, got {self.resolution!r}"
            )
        occ = occ.copy()
        occ.setflags(write=False)
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))

    # ------------------------------------------------------------------ geometry
    @property
    def width(self) -> int:
        """Number of columns."""
        return int(self.occupied.shape[1])

    @property
    def height(self) -> int:
        """Number of rows."""
        return int(self.occupied.shape[0])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """World bounds (x_min, y_min, x_max, y_max) in metres."""
        ox, oy = self.origin
        return ox, oy, ox + self.width * self.resolution, oy + self.height * self.resolution

    def in_bounds(self, cell: Cell) -> bool:
        """Whether ``cell`` lies inside the grid."""
        return 0 <= cell[0] < self.width and 0 <= cell[1] < self.height

    def is_free(self, cell: Cell) -> bool:
        """Whether ``cell`` is inside the grid and not occupied."""
        return self.in_bounds(cell) and not self.occupied[cell[1], cell[0]]

    def world_to_cell(self, x: float, y: float) -> Cell:
        """Cell that contains the world point (x, y) (may be out of bounds)."""
        ox, oy = self.origin
        return math.floor((x - ox) / self.resolution), math.floor((y - oy) / self.resolution)

    def cell_to_world(self, cell: Cell) -> tuple[float, float]:
        """World coordinates of the centre of ``cell``."""
        ox, oy = self.origin
        return ox + (cell[0] + 0.5) * self.resolution, oy + (cell[1] + 0.5) * self.resolution

    def cells_to_world(self, cells: ArrayLike) -> NDArray[np.float64]:
        """Vectorised :meth:`cell_to_world` for an (n, 2) array of cells."""
        c = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
        return (c + 0.5) * self.resolution + np.asarray(self.origin)

    def free_cells(self) -> NDArray[np.int64]:
        """All free cells as an (n, 2) array of (ix, iy), row-major from the bottom."""
        iy, ix = np.nonzero(~self.occupied)
        return np.stack([ix, iy], axis=1)

    def thinnest_obstacle(self) -> float:
        """Shortest run of occupied cells along a row or a column, m (inf on an empty map).

        A one-cell shelf row reads one cell; a wall three cells thick reads three cells.
        """
        runs = []
        for occ in (self.occupied, self.occupied.T):
            padded = np.pad(occ, ((0, 0), (1, 1)), constant_values=False).astype(np.int8)
            edges = np.diff(padded, axis=1).ravel()
            runs.append(np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1))
        lengths = np.concatenate(runs)
        return float(lengths.min()) * self.resolution if len(lengths) else math.inf

    # ------------------------------------------------------------------ derived grids
    def inflated(self, radius: float) -> OccupancyGrid:
        """Grid in which cells whose centre is closer than ``radius`` to an obstacle are blocked.

        The distance is from the cell centre to the nearest occupied cell's boundary (or to the
        map edge), computed with a Euclidean distance transform between cell centres minus half
        a cell. With 1 m cells and a 0.35 m footprint radius nothing extra is blocked; on fine
        Nav2 maps (0.05 m) the inflation is what keeps paths clear of walls.

        Args:
            radius: inflation radius in metres (≥ 0).

        Returns:
            A new grid; the original is unchanged.
        """
        if radius < 0 or not math.isfinite(radius):
            raise LayoutError(f"inflation radius must be >= 0 metres, got {radius!r}")
        if radius == 0:
            return self
        padded = np.pad(self.occupied, 1, constant_values=True)
        dist_cells = ndimage.distance_transform_edt(~padded)[1:-1, 1:-1]
        clearance = (dist_cells - 0.5) * self.resolution
        return OccupancyGrid(self.occupied | (clearance < radius), self.resolution, self.origin)

    def with_blocked(self, points: ArrayLike, keep: tuple[Cell, ...] = ()) -> OccupancyGrid:
        """Grid in which the cells under the world ``points`` (n, 2) are blocked as well.

        A replan around what the sensors see blocks the cells of the seen points; cells in
        ``keep`` (the robot's start and goal cells) and points outside the grid stay as they are.

        Returns:
            A new grid; the original is unchanged.
        """
        occ = self.occupied.copy()
        for x, y in np.asarray(points, dtype=np.float64).reshape(-1, 2):
            c = self.world_to_cell(float(x), float(y))
            if self.in_bounds(c) and c not in keep:
                occ[c[1], c[0]] = True
        return OccupancyGrid(occ, self.resolution, self.origin)

    def distance_field(self, resolution: float = 0.05) -> DistanceField:
        """Exact-ish Euclidean clearance field to shelves and the map boundary.

        Args:
            resolution: sampling step of the field in metres; must divide the cell size into a
                whole number of samples (rounded).

        Returns:
            A :class:`DistanceField` over the grid extent (0 inside shelves).
        """
        k = max(1, round(self.resolution / resolution))
        fine = np.repeat(np.repeat(self.occupied, k, axis=0), k, axis=1)
        padded = np.pad(fine, 1, constant_values=True)
        step = self.resolution / k
        # distance from a sample centre to the nearest blocked sample's centre, minus half a
        # sample, is the distance to the blocked region's boundary to within step/2.
        d = ndimage.distance_transform_edt(~padded)[1:-1, 1:-1]
        d = np.maximum(d - 0.5, 0.0) * step
        return DistanceField(d.astype(np.float32), step, self.origin)

    def signed_distance_field(self, resolution: float = 0.05, margin: float = 1.0) -> DistanceField:
        """Signed clearance: positive in free space, minus the penetration depth inside shelves.

        The field extends ``margin`` metres (at most four cells) beyond the map, where the
        site's walls are, so that a footprint pressed into a wall reads negative too.

        Args:
            resolution: sampling step in metres (rounded to divide the cell size).
            margin: blocked band around the map, metres.

        Returns:
            A :class:`DistanceField` over the grid extent grown by ``margin``.
        """
        k = max(1, round(self.resolution / resolution))
        step = self.resolution / k
        pad = max(1, min(round(margin / step), 4 * k))
        fine = np.repeat(np.repeat(self.occupied, k, axis=0), k, axis=1)
        blocked = np.pad(fine, pad, constant_values=True)
        outside = np.maximum(ndimage.distance_transform_edt(~blocked) - 0.5, 0.0)
        inside = np.maximum(ndimage.distance_transform_edt(blocked) - 0.5, 0.0)
        values = ((outside - inside) * step).astype(np.float32)
        origin = (self.origin[0] - pad * step, self.origin[1] - pad * step)
        return DistanceField(values, step, origin)

    # ------------------------------------------------------------------ search
    def neighbours(self, cell: Cell) -> list[tuple[Cell, float]]:
        """Free 8-neighbours of ``cell`` without corner cutting, with costs in metres."""
        cached = self._neighbours.get(cell)
        if cached is not None:
            return cached
        ix, iy = cell
        out: list[tuple[Cell, float]] = []
        for dx, dy, cost in MOVES:
            n = (ix + dx, iy + dy)
            if not self.is_free(n):
                continue
            if dx and dy and not (self.is_free((ix + dx, iy)) and self.is_free((ix, iy + dy))):
                continue
            out.append((n, cost * self.resolution))
        self._neighbours[cell] = out
        return out

    def octile(self, a: Cell, b: Cell) -> float:
        """Octile distance between two cells, in metres (the A* heuristic)."""
        dx, dy = abs(a[0] - b[0]), abs(a[1] - b[1])
        return (max(dx, dy) + (SQRT2 - 1.0) * min(dx, dy)) * self.resolution

    def neighbour_table(self, *, allow_corner_cutting: bool = False) -> NDArray[np.int64]:
        """Flat-index 8-neighbour table, the array form of :meth:`neighbours` for fast planners.

        Cell ``(ix, iy)`` has flat index ``iy * width + ix``. Column ``d`` of the table is the
        move ``MOVES[d]`` (cost ``MOVES[d][2] * resolution``).

        Args:
            allow_corner_cutting: if True a diagonal move only needs its target cell free (the
                classic MATLAB ACO convention); the default needs both orthogonal cells free.

        Returns:
            Read-only int64 array (height * width, 8): the neighbour's flat index, or -1 where
            the move is not allowed (blocked, outside, corner cutting, or from a blocked cell).
        """
        cached = self._tables.get(allow_corner_cutting)
        if cached is not None:
            return cached
        h, w = self.occupied.shape
        free = np.pad(~self.occupied, 1, constant_values=False)
        iy, ix = np.mgrid[0:h, 0:w]
        table = np.full((h * w, len(MOVES)), -1, dtype=np.int64)
        for d, (dx, dy, _) in enumerate(MOVES):
            ok = free[1 + iy + dy, 1 + ix + dx] & free[1 + iy, 1 + ix]
            if dx and dy and not allow_corner_cutting:
                ok &= free[1 + iy, 1 + ix + dx] & free[1 + iy + dy, 1 + ix]
            table[:, d] = np.where(ok, (iy + dy) * w + (ix + dx), -1).ravel()
        table.setflags(write=False)
        self._tables[allow_corner_cutting] = table
        return table

    def _flat_adjacency(self) -> list[list[tuple[int, float]]]:
        if not self._adjacency:
            table = self.neighbour_table().tolist()
            costs = [m[2] * self.resolution for m in MOVES]
            self._adjacency.extend(
                [(n, costs[d]) for d, n in enumerate(row) if n >= 0] for row in table
            )
        return self._adjacency

    def astar(self, start: Cell, goal: Cell) -> tuple[list[Cell], float]:
        """Optimal 8-connected path without corner cutting (A* with the octile heuristic).

        The search runs on flat cell indices over a cached adjacency list; ties in f are broken
        towards the larger g (deeper nodes first), which expands fewer nodes on open floors.

        Args:
            start: start cell.
            goal: goal cell.

        Returns:
            The list of cells from start to goal inclusive, and its length in metres.

        Raises:
            PlanningError: if start or goal is blocked or no path exists.
        """
        for name, end in (("start", start), ("goal", goal)):
            if not self.is_free(end):
                raise PlanningError(
                    f"{name} cell {end} is blocked or outside the {self.width}x{self.height} grid; "
                    "choose a free cell"
                )
        w = self.width
        adj = self._flat_adjacency()
        s, t = start[1] * w + start[0], goal[1] * w + goal[0]
        gx, gy = goal
        diag = (SQRT2 - 1.0) * self.resolution
        res = self.resolution
        g = [math.inf] * (w * self.height)
        parent = [-1] * (w * self.height)
        closed = bytearray(w * self.height)
        g[s] = 0.0
        heap: list[tuple[float, float, int]] = [(self.octile(start, goal), 0.0, s)]
        pop, push = heapq.heappop, heapq.heappush
        while heap:
            _, neg_g, c = pop(heap)
            if closed[c]:
                continue
            if c == t:
                path = [c]
                while parent[c] >= 0:
                    c = parent[c]
                    path.append(c)
                return [(p % w, p // w) for p in reversed(path)], -neg_g
            closed[c] = 1
            gc = -neg_g
            for n, cost in adj[c]:
                ng = gc + cost
                if ng < g[n] - 1e-12:
                    g[n] = ng
                    parent[n] = c
                    dx = abs(n % w - gx)
                    dy = abs(n // w - gy)
                    h = (dx if dx > dy else dy) * res + diag * (dy if dx > dy else dx)
                    push(heap, (ng + h, -ng, n))
        raise PlanningError(f"no path from {start} to {goal}: the goal is enclosed")

    def reachable_from(self, start: Cell) -> NDArray[np.bool_]:
        """Boolean mask (height, width) of cells reachable from ``start`` (8-connected)."""
        if not self.is_free(start):
            return np.zeros(self.occupied.shape, dtype=bool)
        flat = reachable_flat(self.neighbour_table(), start[1] * self.width + start[0])
        return flat.reshape(self.occupied.shape)


def reachable_flat(table: NDArray[np.int64], start: int) -> NDArray[np.bool_]:
    """Flat mask of the cells reachable from flat index ``start`` over a neighbour table (BFS).

    Args:
        table: a :meth:`OccupancyGrid.neighbour_table` (-1 for a move that is not allowed).
        start: the start's flat index ``iy * width + ix``.
    """
    seen = np.zeros(table.shape[0], dtype=bool)
    seen[start] = True
    todo = deque([start])
    rows = table.tolist()
    while todo:
        for j in rows[todo.popleft()]:
            if j >= 0 and not seen[j]:
                seen[j] = True
                todo.append(j)
    return seen


@dataclass(frozen=True)
class DistanceField:
    """Clearance (metres) to the nearest static obstacle, sampled on a fine regular grid.

    Attributes:
        values: float32 array (rows, cols) indexed [iy, ix] from the lower-left corner.
        resolution: sample spacing in metres.
        origin: world (x, y) of the lower-left corner.
    """

    values: NDArray[np.float32]
    resolution: float
    origin: tuple[float, float]

    def query(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float32]:
        """Clearance at world points (nearest sample; 0 outside the map).

        Args:
            x: x coordinates (any shape).
            y: y coordinates (same shape as ``x``).

        Returns:
            Clearance in metres, same shape as the inputs.
        """
        x = np.asarray(x)
        y = np.asarray(y)
        ix = np.floor((x - self.origin[0]) / self.resolution).astype(np.int64)
        iy = np.floor((y - self.origin[1]) / self.resolution).astype(np.int64)
        h, w = self.values.shape
        inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        out = np.zeros(x.shape, dtype=np.float32)
        out[inside] = self.values[iy[inside], ix[inside]]
        return out
