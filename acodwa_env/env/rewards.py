"""Named reward terms and the shortest-path distance-to-goal they use.

=================  ================================================================
term               value per step
=================  ================================================================
progress           weight x (d_prev - d_now), d = shortest-path distance to the goal
goal               weight on reaching a goal
collision_robot    weight x new robot-robot events
collision_static   weight x new robot-shelf/wall events
collision_obstacle weight x new robot-worker/cart events
time               weight (every step)
=================  ================================================================
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from acodwa_env.config import RewardConfig
from acodwa_env.grid import MOVES, OccupancyGrid

TERMS = (
    "progress", "goal", "collision_robot", "collision_static", "collision_obstacle", "time",
)  # fmt: skip


class GoalDistance:
    """Geodesic distance to goal cells on the 8-connected grid, cached per goal.

    The distance at a point p is min over the free cells c around p of
    ``D(c) + |p - centre(c)|``, which is continuous across cell boundaries.

    Args:
        grid: the floor plan.
    """

    def __init__(self, grid: OccupancyGrid) -> None:
        self.grid = grid
        h, w = grid.occupied.shape
        self.shape = (h, w)
        # the edges of OccupancyGrid.neighbours from every free cell, in its order (cells
        # row-major, moves in MOVES order): the grid's cached neighbour table, read row-major
        table = grid.neighbour_table()
        rows, moves = np.nonzero(table >= 0)
        costs = np.array([m[2] for m in MOVES]) * grid.resolution
        edges = (costs[moves], (rows, table[rows, moves]))
        self.graph = coo_matrix(edges, shape=(h * w, h * w)).tocsr()
        self._cache: dict[tuple[int, int], NDArray[np.float64]] = {}
        self._stack_cells = np.zeros((0, 2), dtype=np.int64)
        self._stack = np.zeros((0, h, w))
        self._stack_goals = b""

    def field(self, goal_cell: tuple[int, int]) -> NDArray[np.float64]:
        """Distance (h, w) from every cell to ``goal_cell`` (inf where unreachable)."""
        f = self._cache.get(goal_cell)
        if f is None:
            h, w = self.shape
            f = dijkstra(self.graph, indices=goal_cell[1] * w + goal_cell[0]).reshape(h, w)
            if len(self._cache) > 256:
                self._cache.clear()
            self._cache[goal_cell] = f
        return f

    def distance(self, xy: NDArray[np.float64], goals: NDArray[np.float64]) -> NDArray[np.float64]:
        """Shortest-path distance (n,) from points (n, 2) to goals (n, 2); inf if unreachable."""
        g = self.grid
        if len(xy) == 0:
            return np.zeros(0)
        goals = np.asarray(goals, dtype=np.float64)
        key = goals.tobytes()
        if key != self._stack_goals:  # the goals change rarely: their cells are found once
            cells = np.floor((goals - np.asarray(g.origin)) / g.resolution).astype(np.int64)
            if cells.shape != self._stack_cells.shape or not np.array_equal(
                cells, self._stack_cells
            ):
                self._stack = np.stack([self.field((int(c[0]), int(c[1]))) for c in cells])
                self._stack_cells = cells
            self._stack_goals = key
        return _geodesic(
            np.ascontiguousarray(xy, dtype=np.float64), self._stack, np.arange(len(xy)),
            g.resolution, g.origin[0], g.origin[1],
        )  # fmt: skip

    def along(self, xy: NDArray[np.float64], goals: NDArray[np.float64]) -> NDArray[np.float64]:
        """As :meth:`distance`, for many points that share a few goals (a trajectory's).

        One field per distinct goal cell rather than one per point; inf where the goal cell is
        blocked or cannot be reached.
        """
        g = self.grid
        if len(xy) == 0:
            return np.zeros(0)
        cells = np.floor(
            (np.asarray(goals, dtype=np.float64) - np.asarray(g.origin)) / g.resolution
        )
        distinct, index = np.unique(cells.astype(np.int64), axis=0, return_inverse=True)
        h, w = self.shape
        fields = [
            self.field((int(c[0]), int(c[1]))) if g.is_free((int(c[0]), int(c[1])))
            else np.full((h, w), np.inf)
            for c in distinct
        ]  # fmt: skip
        return _geodesic(
            np.ascontiguousarray(xy, dtype=np.float64), np.stack(fields),
            np.ascontiguousarray(index.ravel(), dtype=np.int64), g.resolution, g.origin[0],
            g.origin[1],
        )  # fmt: skip


@nb.njit(cache=True)
def _geodesic(xy, stack, index, res, ox, oy):
    # point i reads the field stack[index[i]]
    n = xy.shape[0]
    h, w = stack.shape[1], stack.shape[2]
    out = np.empty(n)
    for i in range(n):
        cx = int(np.floor((xy[i, 0] - ox) / res))
        cy = int(np.floor((xy[i, 1] - oy) / res))
        best = np.inf
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                nx = cx + dx
                ny = cy + dy
                if 0 <= nx < w and 0 <= ny < h:
                    f = stack[index[i], ny, nx]
                    if np.isfinite(f):
                        wx = ox + (nx + 0.5) * res
                        wy = oy + (ny + 0.5) * res
                        d = f + np.hypot(xy[i, 0] - wx, xy[i, 1] - wy)
                        best = min(best, d)
        out[i] = best  # inf when the goal is in another room: no straight-line stand-in
    return out


def reward_terms(
    weights: RewardConfig,
    progress: float,
    reached: bool,
    events: NDArray[np.int64],
) -> dict[str, float]:
    """Named reward terms of one robot for one step.

    Args:
        weights: the term weights.
        progress: shortest-path distance gained this step, m.
        reached: whether the robot reached a goal this step.
        events: new collision events (robot, static, obstacle).

    Returns:
        Term name -> weighted value; the reward is their sum.
    """
    return {
        "progress": weights.progress * progress,
        "goal": weights.goal if reached else 0.0,
        "collision_robot": weights.collision_robot * float(events[0]),
        "collision_static": weights.collision_static * float(events[1]),
        "collision_obstacle": weights.collision_obstacle * float(events[2]),
        "time": weights.time,
    }


def reward_term_array(
    weights: RewardConfig,
    progress: NDArray[np.float64],
    reached: NDArray[np.bool_],
    events: NDArray[np.int64],
) -> NDArray[np.float64]:
    """:func:`reward_terms` of m robots at once, one column per term of :data:`TERMS`.

    Args:
        weights: the term weights.
        progress: (m,) shortest-path distance gained this step, m.
        reached: (m,) whether each robot reached a goal this step.
        events: (m, 3) new collision events (robot, static, obstacle).

    Returns:
        (m, 6) weighted values, each equal to the scalar function's bit for bit.
    """
    ev = events.astype(np.float64)
    out = np.empty((len(progress), len(TERMS)))
    out[:, 0] = weights.progress * progress
    out[:, 1] = np.where(reached, weights.goal, 0.0)
    out[:, 2] = weights.collision_robot * ev[:, 0]
    out[:, 3] = weights.collision_static * ev[:, 1]
    out[:, 4] = weights.collision_obstacle * ev[:, 2]
    out[:, 5] = weights.time
    return out


def term_sums(terms: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rewards (m,) of a :func:`reward_term_array`: terms summed left to right from 0.0.

    The order and the start value are those of Python's ``sum`` over the terms, so a reward is
    the same float whether summed here or from an info's ``reward_<term>`` values.
    """
    out = np.zeros(len(terms))
    for k in range(terms.shape[1]):
        out += terms[:, k]
    return out
