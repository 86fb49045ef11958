"""Rolling-horizon prioritized planning for a fleet on the floor-plan grid.

Robots are planned one after another in priority order with space-time A* (Silver 2005,
cooperative A*); each plan avoids the reservations of the robots planned before it, within a
rolling window of steps (Li et al. 2021). Every robot's current cell is reserved at the start
step before anyone plans, so no plan drives into a robot that is standing still. The priority
is configurable: the robot id, or the task age (the robot whose task started first goes first,
the low-priority-yields rule of Zhang et al. 2021 that the paper cites).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError, PlanningError, TaskError
from acodwa_env.grid import Cell, OccupancyGrid
from baselines.fleet.space_time import (
    ReservationTable,
    distances_to,
    neighbour_table_4,
    pair_astar,
    space_time_astar,
)

Priority = Literal["robot_id", "task_age"]
#: The holder of the cells that workers block (no robot has this id).
BLOCKED = -1


@dataclass(frozen=True)
class FleetTask:
    """What the planner knows of one robot: where it is, where it goes, since when.

    Attributes:
        cell: the robot's current cell (ix, iy).
        goal: its goal cell.
        task_start: the step its current task began (for ``priority="task_age"``).
        also: cells the robot's footprint still covers (a robot between two cells); they are
            held for the first two steps, so that nobody enters them right behind it. A robot
            that stands (``standing``, no committed cells) may wait in its cell in a plan only
            while no robot planned before it enters them: its body is in them until it drives
            off.
        committed: the cells the robot has already claimed ahead of ``cell``, in driving order
            (a moving robot cannot stop short of them): its plan starts with them, one per step,
            and they are reserved before anyone plans.
        waited: control steps the robot has waited so far for a cell of its plan (a robot that
            has waited ``promote_after`` steps or more is planned first).
        standing: the robot is at rest (it published no measured motion). Only a standing robot's
            ``also`` cells constrain its waits (a robot still driving into its cell leaves them
            by itself).
    """

    cell: Cell
    goal: Cell
    task_start: int = 0
    also: tuple[Cell, ...] = ()
    committed: tuple[Cell, ...] = ()
    waited: int = 0
    standing: bool = True


class PrioritizedPlanner:
    """Plans conflict-free (within the window) paths for every robot of a fleet.

    Args:
        grid: the static floor plan.
        window: steps with conflict checks (>= 1); plans continue beyond it unchecked.
        priority: ``"robot_id"`` (lower id first) or ``"task_age"`` (older task first, ties by id).
        retries: replans in which a robot that found no plan is promoted to the front.
        promote_after: a robot that has waited this many control steps for a cell of its plan
            (:attr:`FleetTask.waited`) is planned before the others, the longest wait first,
            so that a wait cannot last for ever behind robots of higher priority.

    Raises:
        ConfigError: for a window < 1 or an unknown priority.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        *,
        window: int = 20,
        priority: Priority = "task_age",
        retries: int = 3,
        promote_after: int = 100,
    ) -> None:
        if not (isinstance(window, int) and not isinstance(window, bool) and window >= 1):
            raise ConfigError(f"window must be an integer >= 1 step, got {window!r}")
        if priority not in ("robot_id", "task_age"):
            raise ConfigError(f"priority must be 'robot_id' or 'task_age', got {priority!r}")
        self.grid = grid
        self.window = window
        self.priority = priority
        self.retries = retries
        self.promote_after = promote_after
        self.table = neighbour_table_4(grid)
        self._rows: list[list[int]] = self.table.tolist()
        self._dist: dict[int, NDArray[np.int64]] = {}
        self._dist_list: dict[int, list[int]] = {}
        self._static: dict[int, NDArray[np.int64]] = {}  # without parked robots (_check)
        self._closed: frozenset[int] = frozenset()  # the parked cells of the distance tables
        #: robots whose plan had to fall back to waiting in the last call (after the retries)
        self.fallbacks: list[int] = []
        #: robots whose goal another robot holds (parked on it) or a worker blocks, in the last
        #: call: they plan up to the goal and wait for it outside (the cell is not planned in)
        self.blocked_goals: list[int] = []

    def order(self, tasks: Mapping[int, FleetTask]) -> list[int]:
        """The robots in planning order (highest priority first).

        The robots promoted for a long wait come first, the longest wait first; then the
        others by the configured priority.
        """
        if self.priority == "robot_id":
            ranked = sorted(tasks)
        else:
            ranked = sorted(tasks, key=lambda r: (tasks[r].task_start, r))
        promoted = [r for r in ranked if tasks[r].waited >= self.promote_after]
        promoted.sort(key=lambda r: -tasks[r].waited)  # stable: ties keep the priority order
        return promoted + [r for r in ranked if r not in promoted]

    def plan(
        self,
        tasks: Mapping[int, FleetTask],
        t0: int = 0,
        blocked: Sequence[Cell] = (),
        parked: Sequence[Cell] = (),
    ) -> dict[int, list[Cell]]:
        """One replan of the whole fleet.

        Args:
            tasks: robot id -> its :class:`FleetTask`.
            t0: the current step.
            blocked: cells that no plan may enter within the window (a worker standing there,
                as the robots' sensors report it); a robot standing on one leaves it.
            parked: cells blocked for good (robots that finished and stay parked; give them in
                ``blocked`` too): the distances that guide the search and the path beyond the
                window go around them, so that a detour that first leads away from the goal
                counts as progress. Without them a robot whose shortest path ran through a
                parked robot found no plan and waited beside it to the end.

        Returns:
            robot id -> its cells, one per step from ``t0``.

        Raises:
            TaskError: if two robots share a cell, or a cell or goal is blocked or unreachable.
        """
        w = self.grid.width
        flat = {r: t.cell[1] * w + t.cell[0] for r, t in tasks.items()}
        self._check(tasks, flat)
        closed = frozenset(iy * w + ix for ix, iy in parked) - set(flat.values())
        if closed != self._closed:  # the distance tables go around the parked robots
            self._closed, self._dist, self._dist_list = closed, {}, {}
        order = self.order(tasks)
        pairs: dict[int, int] = {}
        best: tuple[list[int], dict[int, list[Cell]]] | None = None
        for _ in range(self.retries + 1):
            fallbacks, plans = self._plan_in_order(tasks, flat, order, t0, pairs, blocked)
            if best is None or len(fallbacks) < len(best[0]):
                best = (fallbacks, plans)
            if not fallbacks:
                break
            # the first robot without a plan is planned jointly with the nearest robot ahead of
            # it in the order that is not paired yet (a meeting in a corridor)
            r = fallbacks[0]
            ahead = [
                h for h in order[: order.index(r)] if h not in pairs and h not in pairs.values()
            ]
            if not ahead:
                break
            w = self.grid.width
            pairs[
                min(
                    ahead,
                    key=lambda h: abs(flat[h] % w - flat[r] % w) + abs(flat[h] // w - flat[r] // w),
                )
            ] = r
        assert best is not None
        # a robot without a plan waits in its cell: the robots planned before it must not plan
        # through that cell, so it is held there from the start and the fleet planned again
        held: set[int] = set()
        for _ in range(self.retries + 1):
            if set(best[0]) <= held:
                break
            held |= set(best[0])
            best = self._plan_in_order(tasks, flat, order, t0, pairs, blocked, held)
        self.fallbacks = best[0]
        on_goal = {t.cell: r for r, t in tasks.items() if t.goal == t.cell and not t.committed}
        self.blocked_goals = sorted(
            r
            for r, t in tasks.items()
            if on_goal.get(t.goal, r) != r or t.goal in set(map(tuple, blocked))
        )
        return best[1]

    def _plan_in_order(
        self,
        tasks: Mapping[int, FleetTask],
        flat: Mapping[int, int],
        order: list[int],
        t0: int,
        pairs: Mapping[int, int],
        blocked: Sequence[Cell],
        held: Collection[int] = (),
    ) -> tuple[list[int], dict[int, list[Cell]]]:
        res = ReservationTable()
        w = self.grid.width
        for ix, iy in blocked:
            res.parked.setdefault(iy * w + ix, (BLOCKED, t0))
        for r in sorted(held):  # robots that found no plan before: they wait in their cells
            head = self._committed(tasks[r], flat[r])
            res.reserve(r, head + [head[-1]] * self.window, t0, park=False)
            for c in self._covers(tasks[r]):  # and their bodies stay where they are
                for t in range(t0, t0 + self.window + 1):
                    res.vertex.setdefault((c, t), r)
        for r, c in flat.items():
            # a robot that stands on its goal without claims holds it: it is parked there
            park = tasks[r].goal == tasks[r].cell and not tasks[r].committed
            res.reserve(r, self._committed(tasks[r], c), t0, park=park)
        for r in flat:
            for ix, iy in tasks[r].also:
                for t in (t0, t0 + 1):
                    res.vertex.setdefault((iy * w + ix, t), r)
        fallbacks: list[int] = []
        plans: dict[int, list[Cell]] = {}
        for r in order:
            if r in pairs.values():
                continue  # planned with its partner
            # a joint plan starts both robots at t0: only for robots that stand (none committed)
            free = r in pairs and not (tasks[r].committed or tasks[pairs[r]].committed)
            if free and self._plan_pair(tasks, flat, (r, pairs[r]), t0, res, plans):
                continue
            if not self._plan_one(tasks, flat, r, t0, res, plans):
                fallbacks.append(r)
        for r in pairs.values():
            if r not in plans and not self._plan_one(tasks, flat, r, t0, res, plans):
                fallbacks.append(r)  # its partner's joint plan failed, and alone it has none
        return fallbacks, plans

    def _plan_one(
        self,
        tasks: Mapping[int, FleetTask],
        flat: Mapping[int, int],
        r: int,
        t0: int,
        res: ReservationTable,
        plans: dict[int, list[Cell]],
    ) -> bool:
        """Plans robot ``r`` against ``res``; without a plan it waits in its cell (False)."""
        w = self.grid.width
        goal = tasks[r].goal[1] * w + tasks[r].goal[0]
        head = self._committed(tasks[r], flat[r])
        t_free = t0 + len(head) - 1  # the step at which the committed cells are driven
        ok = True
        try:
            tail = space_time_astar(
                self._rows,
                self._distance_list(goal),
                res,
                r,
                head[-1],
                goal,
                t_free,
                self.window,
                previous=head[-2] if len(head) > 1 else -1,
                covers=self._covers(tasks[r]),
            )
            path = head + tail[1:]
            park = path[-1] == goal and len(path) <= self.window + 1
        except PlanningError:
            path, park, ok = head + [head[-1]] * self.window, False, False
        res.reserve(r, path, t0, park=park)
        plans[r] = [(c % w, c // w) for c in path]
        return ok

    def _plan_pair(
        self,
        tasks: Mapping[int, FleetTask],
        flat: Mapping[int, int],
        pair: tuple[int, int],
        t0: int,
        res: ReservationTable,
        plans: dict[int, list[Cell]],
    ) -> bool:
        w = self.grid.width
        goals = tuple(tasks[r].goal[1] * w + tasks[r].goal[0] for r in pair)
        try:
            paths = pair_astar(
                self.table,
                (self._distances(goals[0]), self._distances(goals[1])),
                res,
                pair,
                (flat[pair[0]], flat[pair[1]]),
                (goals[0], goals[1]),
                t0,
                self.window,
            )
        except PlanningError:
            return False
        for r, path, goal in zip(pair, paths, goals, strict=True):
            res.reserve(r, path, t0, park=path[-1] == goal and len(path) <= self.window + 1)
            plans[r] = [(c % w, c // w) for c in path]
        return True

    def _covers(self, task: FleetTask) -> list[int]:
        """The other cells a standing robot's body covers (:attr:`FleetTask.also`), flat.

        Only for a robot at rest without committed cells: one that drives on, or is still
        driving into its cell, leaves them behind.
        """
        if task.committed or not task.standing:
            return []
        w = self.grid.width
        return [iy * w + ix for ix, iy in task.also]

    def _committed(self, task: FleetTask, flat_cell: int) -> list[int]:
        """The robot's cell and its committed cells, flat (the fixed head of its plan)."""
        w = self.grid.width
        return [flat_cell, *(iy * w + ix for ix, iy in task.committed)]

    def _distances(self, goal: int) -> NDArray[np.int64]:
        """Steps to ``goal`` around the parked robots of the current call."""
        if goal not in self._dist:
            self._dist[goal] = distances_to(self.table, goal, self._closed)
        return self._dist[goal]

    def _static_distances(self, goal: int) -> NDArray[np.int64]:
        """Steps to ``goal`` over the floor plan alone."""
        if goal not in self._static:
            self._static[goal] = distances_to(self.table, goal)
        return self._static[goal]

    def _distance_list(self, goal: int) -> list[int]:
        if goal not in self._dist_list:
            self._dist_list[goal] = self._distances(goal).tolist()
        return self._dist_list[goal]

    def _check(self, tasks: Mapping[int, FleetTask], flat: Mapping[int, int]) -> None:
        seen: dict[int, int] = {}
        for r, c in flat.items():
            if c in seen:
                raise TaskError(
                    f"robots {seen[c]} and {r} are both on cell {tasks[r].cell}; "
                    "give every robot its own start cell"
                )
            seen[c] = r
        for r, t in tasks.items():
            for what, cell in (("cell", t.cell), ("goal", t.goal)):
                if not self.grid.is_free(cell):
                    raise TaskError(f"robot {r}: {what} {cell} is blocked or off the grid")
            goal = t.goal[1] * self.grid.width + t.goal[0]
            if self._static_distances(goal)[flat[r]] < 0:
                raise TaskError(f"robot {r}: goal {t.goal} is unreachable from {t.cell}")


def find_conflicts(
    plans: Mapping[int, list[Cell]], horizon: int
) -> list[tuple[str, int, int, int]]:
    """Vertex, swap and following conflicts among ``plans`` in their first ``horizon`` steps.

    A plan that ends stays in its last cell. Returns ``(kind, robot_a, robot_b, step)`` tuples.
    """

    def at(path: list[Cell], t: int) -> Cell:
        return path[min(t, len(path) - 1)]

    out = []
    robots = sorted(plans)
    for t in range(horizon):
        for i, a in enumerate(robots):
            for b in robots[i + 1 :]:
                pa, pb = plans[a], plans[b]
                if at(pa, t + 1) == at(pb, t + 1):
                    out.append(("vertex", a, b, t + 1))
                elif at(pa, t) == at(pb, t + 1) and at(pb, t) == at(pa, t + 1):
                    out.append(("swap", a, b, t))
                elif (at(pa, t + 1) == at(pb, t) != at(pa, t)) or (
                    at(pb, t + 1) == at(pa, t) != at(pb, t)
                ):
                    out.append(("following", a, b, t))
    return out
