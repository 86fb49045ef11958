"""Starts, goals and the handling-task sequence of each robot.

Random tasks draw distinct free cells from the episode's task stream; a goal is at least
``tasks.min_distance`` metres (straight line) from its start, reachable from it, and at least
:func:`goal_spacing` from the goals of the robots drawn before it. In handling
mode a robot alternates between a pick-up cell (a free cell facing a shelf) and a drop-off station
(the layout's ``S`` cells, or pick-up cells when the layout has none).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acodwa_env.config import EnvConfig
from acodwa_env.errors import TaskError
from acodwa_env.grid import Cell, OccupancyGrid
from acodwa_env.layouts import Layout, load_movingai_scen

#: Margin over the footprint's bounding radius for random starts and goals, m.
ROOMY_MARGIN = 0.02
#: Step of the distance field that measures the clearance of cell centres, m (reads it to 2.5 cm).
ROOMY_FIELD_STEP = 0.05


def goal_spacing(radius: float) -> float:
    """Least distance between two robots' random goals, m: two bounding radii and a margin.

    Robots whose centres are this far apart do not overlap at any heading (0.88 m for the
    default 0.43 m radius).
    """
    return 2.0 * radius + ROOMY_MARGIN


def roomy_cells(grid: OccupancyGrid, radius: float) -> NDArray[np.int64]:
    """Free cells where a robot of bounding radius ``radius`` fits at any heading.

    The clearance of each cell centre to the shelves and the site edge is read from the grid's
    5 cm distance field, so a centre diagonal to a shelf corner counts its distance to the corner
    (0.35 m on 0.5 m cells, which the centre-to-centre estimate of
    :meth:`OccupancyGrid.inflated` puts at 0.46 m: a robot turned there overlapped the corner).
    With the 0.43 m radius of the default robot every free cell of a 1 m grid qualifies.

    Args:
        grid: the floor plan.
        radius: the footprint's bounding radius, m.

    Returns:
        (n, 2) cells (ix, iy) whose clearance is at least ``radius + ROOMY_MARGIN``.
    """
    free = grid.free_cells()
    xy = grid.cells_to_world(free)
    clearance = grid.distance_field(ROOMY_FIELD_STEP).query(xy[:, 0], xy[:, 1])
    return free[clearance >= radius + ROOMY_MARGIN]


class TaskSampler:
    """Draws starts and goals for one episode.

    Args:
        layout: the floor plan.
        config: the environment configuration.
        rng: the episode's task stream.
        cache: a dict kept across episodes of the same layout (connected components).
    """

    def __init__(
        self,
        layout: Layout,
        config: EnvConfig,
        rng: np.random.Generator,
        cache: dict[str, Any] | None = None,
    ) -> None:
        self._cache = {} if cache is None else cache
        self.layout = layout
        self.config = config
        self.rng = rng
        self.grid = layout.grid
        roomy = self._cache.get("roomy")
        if roomy is None:
            roomy = roomy_cells(self.grid, config.robot.radius)
            self._cache["roomy"] = roomy
        self.free = roomy if len(roomy) else self.grid.free_cells()
        pick = layout.pickup_cells()
        self.pickups = pick if len(pick) else self.free
        self.stations = layout.stations if len(layout.stations) else self.pickups

    def _check_free_point(self, what: str, x: float, y: float) -> Cell:
        cell = self.grid.world_to_cell(x, y)
        if not self.grid.is_free(cell):
            raise TaskError(
                f"{what} ({x:.3f}, {y:.3f}) lies in a shelf or outside the "
                f"{self.grid.extent[2] - self.grid.extent[0]:.1f} x "
                f"{self.grid.extent[3] - self.grid.extent[1]:.1f} m site (cell {cell}); "
                "move it to a free cell"
            )
        return cell

    def starts_and_goals(self) -> tuple[NDArray[np.float64], NDArray[np.float64], list[Cell]]:
        """Returns (starts (n, 3), goals (n, 2), start cells) after validating them.

        Raises:
            TaskError: for a blocked or unreachable start or goal, or too many robots.
        """
        cfg = self.config
        tasks = cfg.tasks
        n = cfg.n_robots
        if n > len(self.free):
            raise TaskError(
                f"n_robots={n} but layout {self.layout.name!r} has only {len(self.free)} free "
                "cells; use fewer robots or a larger layout"
            )
        if tasks.scenario is not None:
            rows = load_movingai_scen(tasks.scenario, self.layout)[tasks.scenario_offset :]
            if len(rows) < n:
                raise TaskError(
                    f"scenario {tasks.scenario} has {len(rows)} rows after offset "
                    f"{tasks.scenario_offset}, need {n} (one per robot)"
                )
            for i, row in enumerate(rows[:n]):
                for what, cell in (("start", row.start), ("goal", row.goal)):
                    if not self.grid.is_free(cell):
                        raise TaskError(
                            f"{tasks.scenario} line {row.line}: {what} "
                            f"{row.file_xy(cell, self.grid.height)} of robot_{i} is a blocked "
                            f"cell of {self.layout.name!r}; fix the row or use "
                            "tasks.scenario_offset to skip it"
                        )
            start_cells = [r.start for r in rows[:n]]
            goal_cells: list[Cell] | None = [r.goal for r in rows[:n]]
            starts = np.array(
                [(*self.grid.cell_to_world(c), self.rng.uniform(-math.pi, math.pi))
                 for c in start_cells]
            )  # fmt: skip
        elif tasks.starts is not None:
            starts = np.array(tasks.starts, dtype=np.float64)
            start_cells = [
                self._check_free_point(f"start of robot_{i}", s[0], s[1])
                for i, s in enumerate(starts)
            ]
            goal_cells = None
        else:
            idx = self.rng.choice(len(self.free), size=n, replace=False)
            start_cells = [(int(self.free[k, 0]), int(self.free[k, 1])) for k in idx]
            starts = np.array(
                [(*self.grid.cell_to_world(c), self.rng.uniform(-math.pi, math.pi))
                 for c in start_cells]
            )  # fmt: skip
            goal_cells = None
        if len(set(start_cells)) != len(start_cells):
            raise TaskError(f"two robots share a start cell: {start_cells}; give distinct starts")
        for i, c in enumerate(start_cells):
            if not self.grid.is_free(c):
                raise TaskError(f"start cell {c} of robot_{i} is blocked; choose a free cell")
        if goal_cells is not None:
            goals = self.grid.cells_to_world(goal_cells)
        elif tasks.goals is not None:
            goals = np.array(tasks.goals, dtype=np.float64)
            goal_cells = [
                self._check_free_point(f"goal of robot_{i}", g[0], g[1])
                for i, g in enumerate(goals)
            ]
        else:
            goal_cells = []
            for i, c in enumerate(start_cells):
                goal_cells.append(self._random_goal(c, goal_cells, i))
            goals = self.grid.cells_to_world(goal_cells)
        for i, (s, g) in enumerate(zip(start_cells, goal_cells, strict=True)):
            if not self._reachable(s)[g[1], g[0]]:
                raise TaskError(
                    f"goal {tuple(np.round(goals[i], 3))} of robot_{i} cannot be reached from "
                    f"its start {tuple(np.round(starts[i, :2], 3))}: it is enclosed by shelves"
                )
        if tasks.mode == "handling":
            for i, c in enumerate(start_cells):
                self._check_station_reachable(i, c)
        return starts, goals, start_cells

    def _check_station_reachable(self, robot: int, start: Cell) -> None:
        """Handling mode needs a drop-off station and a second cell in the robot's room."""
        mask = self._reachable(start)
        stations = self.stations[mask[self.stations[:, 1], self.stations[:, 0]]]
        x, y = self.grid.cell_to_world(start)
        where = f"robot_{robot} starts in cell {start} ({x:.2f}, {y:.2f} m)"
        if len(stations) == 0:
            kind = "'S' station" if len(self.layout.stations) else "free cell facing a shelf"
            raise TaskError(
                f"{where}, a room with no reachable drop-off station (no {kind} can be reached "
                "from it) in handling mode; add an 'S' cell to that room, move the start, or "
                "use tasks.mode=single"
            )
        if int(mask.sum()) < 2:
            raise TaskError(
                f"{where}, a room of one cell: handling mode has no next goal to give; move the "
                "start or use tasks.mode=single"
            )

    def _reachable(self, start: Cell) -> NDArray[np.bool_]:
        cache = self._cache
        label = cache.get("labels")
        if label is None:
            label = -np.ones(self.grid.occupied.shape, dtype=np.int64)
            k = 0
            for c in self.free:
                cx, cy = int(c[0]), int(c[1])
                if label[cy, cx] < 0:
                    label[self.grid.reachable_from((cx, cy))] = k
                    k += 1
            cache["labels"] = label
        return label == label[start[1], start[0]]

    def _random_goal(self, start: Cell, taken: list[Cell], robot: int) -> Cell:
        """A random free goal reachable from ``start``, ``tasks.min_distance`` from it.

        It keeps :func:`goal_spacing` from the goals drawn before it (``taken``): two robots
        parked on goals closer than that would overlap at some heading, so one of them could
        never reach its own. On 1 m cells every other cell qualifies (the draw is the one of
        distinct cells); on 0.5 m cells the neighbours of a taken goal do not.
        """
        mask = self._reachable(start)
        cand = self.free[mask[self.free[:, 1], self.free[:, 0]]]
        sx, sy = self.grid.cell_to_world(start)
        xy = self.grid.cells_to_world(cand)
        keep = np.hypot(xy[:, 0] - sx, xy[:, 1] - sy) >= self.config.tasks.min_distance
        spacing = goal_spacing(self.config.robot.radius)
        for g in self.grid.cells_to_world(taken) if taken else ():
            keep &= np.hypot(xy[:, 0] - g[0], xy[:, 1] - g[1]) >= spacing
        cand = cand[keep]
        if len(cand) == 0:
            raise TaskError(
                f"no free reachable goal at least tasks.min_distance="
                f"{self.config.tasks.min_distance} m from robot_{robot}'s start {start} and "
                f"{spacing:.2f} m from the other robots' goals; lower tasks.min_distance or "
                "use fewer robots"
            )
        c = cand[self.rng.integers(len(cand))]
        return int(c[0]), int(c[1])

    def next_handling_goal(self, task_index: int, here: Cell, reached: Cell) -> NDArray[np.float64]:
        """The goal after ``task_index`` completed tasks: drop-off after pick-up and back.

        The goal lies in the room of the goal just reached (the reset checked that the room has
        a drop-off station) and is neither that cell nor the robot's own. When the pool of the
        turn (stations or pick-ups) has no such cell, the other pool is used, then any other
        free cell of the room.

        Args:
            task_index: number of tasks the robot has completed.
            here: the robot's current cell.
            reached: the cell of the goal just reached (free; in the robot's room).

        Returns:
            The next goal (x, y).
        """
        mask = self._reachable(reached)
        room = np.argwhere(mask)[:, ::-1]
        first, second = (
            (self.stations, self.pickups) if task_index % 2 == 1 else (self.pickups, self.stations)
        )
        for pool in (first, second, room):
            ok = pool[
                mask[pool[:, 1], pool[:, 0]]
                & ((pool[:, 0] != here[0]) | (pool[:, 1] != here[1]))
                & ((pool[:, 0] != reached[0]) | (pool[:, 1] != reached[1]))
            ]
            if len(ok):
                c = ok[self.rng.integers(len(ok))]
                return np.array(self.grid.cell_to_world((int(c[0]), int(c[1]))))
        raise TaskError(f"the room of cell {reached} has no cell for a next goal")  # reset checks

    def obstacle_cells(self, n: int, avoid: list[Cell]) -> list[Cell]:
        """Distinct free start cells for ``n`` moving obstacles, not next to any robot start."""
        if n == 0:
            return []
        blocked = set()
        for cx, cy in avoid:
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    blocked.add((cx + dx, cy + dy))
        cand = [(int(c[0]), int(c[1])) for c in self.free if (int(c[0]), int(c[1])) not in blocked]
        if len(cand) < n:
            raise TaskError(
                f"{n} moving obstacles do not fit: only {len(cand)} free cells away from robots"
            )
        idx = self.rng.choice(len(cand), size=n, replace=False)
        return [cand[k] for k in idx]
