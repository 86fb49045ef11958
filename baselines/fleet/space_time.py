"""Space-time A* against a reservation table: the core of the coordinated fleet baseline.

Time is discrete (one step = one cell move or one wait). A robot's plan is a list of flat cell
indices ``iy * width + ix``, one per step from its start step. The grid moves are the 4
orthogonal ones plus waiting: with 1 m cells and a 0.7 x 0.5 m robot, a diagonal move between
two robots on the orthogonal cells would sweep their corners, so multi-agent path finding on
warehouse grids uses 4-connected moves (Stern et al. 2019).

Three conflicts are reserved (docs/planners.md, "Fleet coordination"):

- **vertex**: two robots in one cell at one step;
- **edge** (swap): two robots exchanging cells during one step;
- **following**: entering at step t + 1 a cell that another robot occupies at step t. Forbidding
  it leaves one step of distance between robots in a row, the margin continuous physics needs
  when a robot lags behind its schedule.

Conflicts are only checked within a rolling window of ``window`` steps (rolling-horizon
planning, Li et al. 2021): beyond it the plan continues along a shortest path, to be replanned
before it is executed.
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError, PlanningError
from acodwa_env.grid import OccupancyGrid

#: The 4 orthogonal moves, then waiting.
MOVES_4 = ((1, 0), (-1, 0), (0, 1), (0, -1), (0, 0))


def neighbour_table_4(grid: OccupancyGrid) -> NDArray[np.int64]:
    """(h*w, 5) flat neighbours over :data:`MOVES_4` (-1 where blocked; wait = the cell)."""
    h, w = grid.occupied.shape
    free = np.pad(~grid.occupied, 1, constant_values=False)
    iy, ix = np.mgrid[0:h, 0:w]
    table = np.full((h * w, len(MOVES_4)), -1, dtype=np.int64)
    for d, (dx, dy) in enumerate(MOVES_4):
        ok = free[1 + iy + dy, 1 + ix + dx] & free[1 + iy, 1 + ix]
        table[:, d] = np.where(ok, (iy + dy) * w + (ix + dx), -1).ravel()
    return table


def distances_to(
    table: NDArray[np.int64], goal: int, closed: Collection[int] = ()
) -> NDArray[np.int64]:
    """Steps from every cell to ``goal`` over the 4-connected moves (-1 where unreachable).

    ``closed`` cells (flat) are not passed through (robots parked there for good); the goal
    itself is always the origin of the search.
    """
    dist = np.full(table.shape[0], -1, dtype=np.int64)
    dist[goal] = 0
    todo = deque([goal])
    rows = table[:, :4].tolist()
    shut = set(closed)
    while todo:
        c = todo.popleft()
        for n in rows[c]:  # the 4-connected moves are symmetric
            if n >= 0 and dist[n] < 0 and n not in shut:
                dist[n] = dist[c] + 1
                todo.append(n)
    return dist


@dataclass
class ReservationTable:
    """Who holds which cell at which step, and which moves are taken.

    Attributes:
        vertex: ``(cell, t) -> robot``.
        edge: ``(from_cell, to_cell, t) -> robot`` for a move during step t -> t + 1.
        parked: ``cell -> (robot, t)``: the robot stays in the cell from step t on.
    """

    vertex: dict[tuple[int, int], int] = field(default_factory=dict)
    edge: dict[tuple[int, int, int], int] = field(default_factory=dict)
    parked: dict[int, tuple[int, int]] = field(default_factory=dict)

    def holder(self, cell: int, t: int) -> int | None:
        """The robot in ``cell`` at step ``t``, if any."""
        r = self.vertex.get((cell, t))
        if r is not None:
            return r
        park = self.parked.get(cell)
        if park is not None and t >= park[1]:
            return park[0]
        return None

    def can_move(self, robot: int, a: int, b: int, t: int) -> bool:
        """Whether ``robot`` may go from ``a`` at step t to ``b`` at step t + 1."""
        # vertex at t + 1; following both ways: b held at t (I would follow), or entered at
        # t + 2 by another robot while I am still in it (it would follow me)
        for cell, step in ((b, t + 1), (b, t), (b, t + 2)):
            r = self.holder(cell, step)
            if r is not None and r != robot:
                return False
        r = self.edge.get((b, a, t))
        return r is None or r == robot

    def reserve(self, robot: int, path: list[int], t0: int, *, park: bool) -> None:
        """Reserves ``path`` (one cell per step from ``t0``); ``park`` holds its last cell."""
        for k, c in enumerate(path):
            self.vertex[(c, t0 + k)] = robot
            if k:
                self.edge[(path[k - 1], c, t0 + k - 1)] = robot
        if park:
            self.parked[path[-1]] = (robot, t0 + len(path) - 1)


def space_time_astar(
    table: NDArray[np.int64] | list[list[int]],
    dist: NDArray[np.int64] | list[int],
    reservations: ReservationTable,
    robot: int,
    start: int,
    goal: int,
    t0: int,
    window: int,
    max_expansions: int = 200_000,
    previous: int = -1,
    covers: Sequence[int] = (),
) -> list[int]:
    """The shortest conflict-free plan from ``start`` at step ``t0`` towards ``goal``.

    Conflicts are checked for steps before ``t0 + window``; a state at ``t0 + window`` that is
    closer to the goal than the start is completed along ``dist`` (a plan that makes no progress
    within the window is no plan). Arriving at the goal ends the plan only if no reserved robot
    passes the goal cell later within the window (the robot then stays there).

    Args:
        table: :func:`neighbour_table_4` of the grid (or its ``tolist()``, which a caller that
            plans many robots converts once).
        dist: :func:`distances_to` the goal (or its ``tolist()``).
        reservations: the higher-priority robots' plans.
        robot: this robot's id (its own reservations never block it).
        start: start cell (flat).
        goal: goal cell (flat).
        t0: the start step.
        window: steps with conflict checks (>= 1).
        max_expansions: search budget before :class:`PlanningError`.
        previous: the cell the robot drove into ``start`` from (-1: none), for the
            reversal rule.
        covers: other cells that the robot's body covers while it stands in ``start`` (off its
            centre): a wait there before it first leaves needs them free of other robots at the
            next step, so that no plan has a robot enter a cell that a standing robot's body is in.

    A move straight back into the cell the robot came from (a reversal) is taken only after a
    wait: physically the robot stops and turns in place there, so a reversal costs two steps.

    Returns:
        The cells, one per step from ``t0`` (the first is ``start``).

    Raises:
        PlanningError: if the goal is unreachable or no plan fits the budget.
    """
    if window < 1:
        raise ConfigError(f"window must be >= 1 step, got {window!r}")
    rows = table if isinstance(table, list) else table.tolist()
    dist = dist if isinstance(dist, list) else dist.tolist()
    if dist[start] < 0:
        raise PlanningError(f"cell {start} cannot reach goal {goal} on the 4-connected grid")
    horizon = t0 + window
    parent: dict[tuple[int, int], tuple[int, int] | None] = {(start, t0): None}
    heap = [(dist[start], 0, start, t0)]
    expansions = 0
    unmoved = {t0}  # the steps at which the robot still stands where it started
    while heap:
        _, g, c, t = heapq.heappop(heap)
        expansions += 1
        if expansions > max_expansions:
            raise PlanningError(f"robot {robot}: no plan within {max_expansions} expansions")
        if c == goal and _goal_stays_free(reservations, robot, c, t, horizon):
            return _unwind(parent, (c, t)) + _descend(rows, dist, c)
        if t >= horizon and dist[c] < dist[start]:  # progress within the window
            return _unwind(parent, (c, t)) + _descend(rows, dist, c)
        if t >= horizon:
            continue  # no progress along this branch within the window
        came = parent[(c, t)]
        back = previous if came is None else came[0]  # a reversal goes there (after a wait)
        for n in rows[c]:
            if n < 0 or dist[n] < 0 or (n, t + 1) in parent or (n == back and n != c):
                continue
            if not reservations.can_move(robot, c, n, t):
                continue
            stays = n == c == start and t in unmoved
            if stays and not _cells_free(reservations, robot, covers, t + 1):
                continue  # another robot enters a cell its standing body covers
            parent[(n, t + 1)] = (c, t)
            if stays:
                unmoved.add(t + 1)
            heapq.heappush(heap, (g + 1 + dist[n], g + 1, n, t + 1))
    raise PlanningError(f"robot {robot}: every plan from {start} is blocked within the window")


def _cells_free(res: ReservationTable, robot: int, cells: Sequence[int], t: int) -> bool:
    return all(res.holder(c, t) in (None, robot) for c in cells)


def _goal_stays_free(res: ReservationTable, robot: int, cell: int, t: int, horizon: int) -> bool:
    return all(res.holder(cell, s) in (None, robot) for s in range(t + 1, horizon + 1))


def _unwind(parent: dict[tuple[int, int], tuple[int, int] | None], state: tuple[int, int]):
    out: list[int] = []
    node: tuple[int, int] | None = state
    while node is not None:
        out.append(node[0])
        node = parent[node]
    return out[::-1]


def _descend(rows: list[list[int]], dist: list[int], cell: int) -> list[int]:
    """The rest of a shortest path from ``cell`` to the goal, ``cell`` excluded."""
    out = []
    while dist[cell] > 0:
        cell = min((n for n in rows[cell][:4] if n >= 0 and dist[n] >= 0), key=lambda n: dist[n])
        out.append(cell)
    return out


def pair_astar(
    table: NDArray[np.int64],
    dists: tuple[NDArray[np.int64], NDArray[np.int64]],
    reservations: ReservationTable,
    robots: tuple[int, int],
    starts: tuple[int, int],
    goals: tuple[int, int],
    t0: int,
    window: int,
    max_expansions: int = 4_000,
) -> tuple[list[int], list[int]]:
    """Joint space-time A* for two robots that block each other (a swap in a corridor).

    Prioritized planning cannot resolve a head-on meeting in a 1-cell corridor with a bay: the
    robot planned first never waits for the other. Searching the pair's joint states finds the
    plan in which one of them waits while the other steps into the bay. Both robots respect
    ``reservations`` (the other robots) and the vertex, swap and following rules between them.
    The cost is the number of robot-steps spent away from the goal (sum of costs). Unlike a
    single robot's plan, a joint plan must bring both robots to their goals within the window:
    a meeting that is only postponed is not resolved.

    Returns:
        The two plans, one cell per step from ``t0``.

    Raises:
        PlanningError: if no joint plan fits the budget.
    """
    (ra, rb), (ga, gb) = robots, goals
    da, db = dists
    rows = table.tolist()
    horizon = t0 + window
    start = (starts[0], starts[1], t0)
    parent: dict[tuple[int, int, int], tuple[int, int, int] | None] = {start: None}
    heap = [(int(da[starts[0]] + db[starts[1]]), 0, start)]
    expansions = 0
    while heap:
        _, g, state = heapq.heappop(heap)
        a, b, t = state
        expansions += 1
        if expansions > max_expansions:
            break
        done = a == ga and b == gb
        arrived = (
            done
            and _goal_stays_free(reservations, ra, a, t, horizon)
            and _goal_stays_free(reservations, rb, b, t, horizon)
        )
        if arrived:
            return _unwind_pair(parent, state)
        if t >= horizon:
            continue  # the pair must be resolved within the window
        came = parent[state]
        back_a, back_b = (-1, -1) if came is None else (came[0], came[1])  # reversals: after a wait
        for na in rows[a]:
            if na < 0 or da[na] < 0 or not reservations.can_move(ra, a, na, t):
                continue
            if na == back_a != a:
                continue
            for nb in rows[b]:
                if nb < 0 or db[nb] < 0 or (na, nb, t + 1) in parent or nb == back_b != b:
                    continue
                if na == nb or (na == b and nb == a) or (na == b != a) or (nb == a != b):
                    continue  # vertex, swap, or one following the other
                if not reservations.can_move(rb, b, nb, t):
                    continue
                step = int(na != ga) + int(nb != gb)
                parent[(na, nb, t + 1)] = state
                heapq.heappush(heap, (g + step + int(da[na] + db[nb]), g + step, (na, nb, t + 1)))
    raise PlanningError(f"robots {ra} and {rb}: no joint plan within the window and budget")


def _unwind_pair(
    parent: dict[tuple[int, int, int], tuple[int, int, int] | None], state: tuple[int, int, int]
) -> tuple[list[int], list[int]]:
    a_out: list[int] = []
    b_out: list[int] = []
    node: tuple[int, int, int] | None = state
    while node is not None:
        a_out.append(node[0])
        b_out.append(node[1])
        node = parent[node]
    return a_out[::-1], b_out[::-1]
