"""A plain-Python reference of the prioritized space-time planner, written for reading.

:class:`baselines.fleet.PrioritizedPlanner` works on flat cell indices with a precomputed
neighbour table and cached distance tables. This module plans the same fleet the obvious way:
cells are ``(x, y)`` tuples, the free cells a set, distances a dict filled by breadth-first
search per call, reservations dicts keyed by cells. It follows the same rules (docs/planners.md,
"Fleet coordination") and breaks ties the same way (the heap orders by f, then g, then the flat
index ``y * width + x``, then the step; moves in the order +x, -x, +y, -y, wait), so both give the
same plans. It is the reference that ``benchmarks/bench_fleet.py`` times the planner against and
``tests/test_fleet.py`` checks it with. It covers the prioritized pass: robots without a plan wait
in their cell (the planner's joint retries for corridor meetings are not part of it).
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Mapping

from acodwa_env.grid import Cell, OccupancyGrid
from baselines.fleet.prioritized import FleetTask, Priority

MOVES = ((1, 0), (-1, 0), (0, 1), (0, -1))


def plan_fleet_reference(
    grid: OccupancyGrid,
    tasks: Mapping[int, FleetTask],
    *,
    window: int = 20,
    priority: Priority = "task_age",
) -> dict[int, list[Cell]]:
    """Plans every robot in priority order against the reservations of those before it.

    Args:
        grid: the floor plan.
        tasks: robot id -> its task (cells, goals and committed cells as for the planner).
        window: steps with conflict checks.
        priority: ``"robot_id"`` or ``"task_age"``.

    Returns:
        robot id -> its cells, one per step from step 0.
    """
    free = {(x, y) for x in range(grid.width) for y in range(grid.height) if grid.is_free((x, y))}
    at: dict[tuple[Cell, int], int] = {}  # (cell, step) -> robot
    moves: dict[tuple[Cell, Cell, int], int] = {}  # (from, to, step) -> robot
    parked: dict[Cell, tuple[int, int]] = {}  # cell -> (robot, from step)
    heads = {r: [t.cell, *t.committed] for r, t in tasks.items()}
    for r, head in heads.items():
        _reserve(at, moves, r, head)
        if tasks[r].goal == tasks[r].cell and not tasks[r].committed:
            parked[tasks[r].cell] = (r, 0)  # standing on its goal: it holds it
    for r, t in tasks.items():
        for cell in t.also:
            for step in (0, 1):
                at.setdefault((cell, step), r)
    if priority == "robot_id":
        order = sorted(tasks)
    else:
        order = sorted(tasks, key=lambda r: (tasks[r].task_start, r))
    plans: dict[int, list[Cell]] = {}
    for r in order:
        goal = tasks[r].goal
        dist = _distances(free, goal)
        head = heads[r]
        t_free = len(head) - 1  # the step at which the committed cells are driven
        back = head[-2] if len(head) > 1 else None
        standing = tasks[r].standing and not tasks[r].committed
        covers = tasks[r].also if standing else ()  # the cells its standing body covers
        tail = _search(
            grid.width, free, dist, at, moves, parked, r, head[-1], goal, t_free, window, back,
            covers,
        )  # fmt: skip
        path = head + [head[-1]] * window if tail is None else head + tail[1:]
        _reserve(at, moves, r, path)
        if path[-1] == goal and len(path) <= window + 1:
            parked[goal] = (r, len(path) - 1)
        plans[r] = path
    return plans


def _reserve(
    at: dict[tuple[Cell, int], int],
    moves: dict[tuple[Cell, Cell, int], int],
    robot: int,
    path: list[Cell],
) -> None:
    for step, cell in enumerate(path):
        at[(cell, step)] = robot
        if step:
            moves[(path[step - 1], cell, step - 1)] = robot


def _holder(
    at: dict[tuple[Cell, int], int], parked: dict[Cell, tuple[int, int]], cell: Cell, step: int
) -> int | None:
    if (cell, step) in at:
        return at[(cell, step)]
    if cell in parked and step >= parked[cell][1]:
        return parked[cell][0]
    return None


def _distances(free: set[Cell], goal: Cell) -> dict[Cell, int]:
    """Steps to ``goal`` from every cell that reaches it (breadth-first search)."""
    dist = {goal: 0}
    todo = deque([goal])
    while todo:
        x, y = todo.popleft()
        for dx, dy in MOVES:
            n = (x + dx, y + dy)
            if n in free and n not in dist:
                dist[n] = dist[(x, y)] + 1
                todo.append(n)
    return dist


def _search(
    width: int,
    free: set[Cell],
    dist: dict[Cell, int],
    at: dict[tuple[Cell, int], int],
    moves: dict[tuple[Cell, Cell, int], int],
    parked: dict[Cell, tuple[int, int]],
    robot: int,
    start: Cell,
    goal: Cell,
    t0: int,
    window: int,
    previous: Cell | None = None,
    covers: tuple[Cell, ...] = (),
) -> list[Cell] | None:
    """Space-time A* from ``start`` at step ``t0``; None if every plan is blocked.

    A move back into the cell the robot came from (``previous`` for the start) needs a wait
    first. Before the robot first leaves ``start``, a wait there needs the cells its body
    ``covers`` free of the other robots at the next step.
    """
    if start not in dist:
        return None
    horizon = t0 + window
    parent: dict[tuple[Cell, int], tuple[Cell, int] | None] = {(start, t0): None}
    heap = [(dist[start], 0, start[1] * width + start[0], t0, start)]
    standing = {t0}  # the steps at which the robot has not left the start yet
    while heap:
        _, g, _, t, cell = heapq.heappop(heap)
        arrived = cell == goal and all(
            _holder(at, parked, cell, s) in (None, robot) for s in range(t + 1, horizon + 1)
        )
        if arrived or (t >= horizon and dist[cell] < dist[start]):
            return _unwind(parent, (cell, t)) + _descend(dist, cell)
        if t >= horizon:
            continue
        x, y = cell
        came = parent[(cell, t)]
        back = previous if came is None else came[0]
        for n in [(x + dx, y + dy) for dx, dy in MOVES] + [cell]:
            if n not in free or n not in dist or (n, t + 1) in parent:
                continue
            if n == back and n != cell:
                continue  # a reversal: only after a wait
            blocked = any(_holder(at, parked, n, s) not in (None, robot) for s in (t + 1, t, t + 2))
            if blocked or moves.get((n, cell, t), robot) != robot:
                continue
            if n == cell == start and t in standing:
                if any(_holder(at, parked, c, t + 1) not in (None, robot) for c in covers):
                    continue  # a robot planned before it enters a cell its body is in
                standing.add(t + 1)
            parent[(n, t + 1)] = (cell, t)
            heapq.heappush(heap, (g + 1 + dist[n], g + 1, n[1] * width + n[0], t + 1, n))
    return None


def _unwind(
    parent: dict[tuple[Cell, int], tuple[Cell, int] | None], state: tuple[Cell, int]
) -> list[Cell]:
    out = []
    node: tuple[Cell, int] | None = state
    while node is not None:
        out.append(node[0])
        node = parent[node]
    return out[::-1]


def _descend(dist: dict[Cell, int], cell: Cell) -> list[Cell]:
    out = []
    while dist[cell] > 0:
        x, y = cell
        steps = [(x + dx, y + dy) for dx, dy in MOVES if (x + dx, y + dy) in dist]
        cell = min(steps, key=lambda n: dist[n])
        out.append(cell)
    return out
