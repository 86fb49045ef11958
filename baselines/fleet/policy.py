"""The coordinated fleet baseline as a policy: prioritized plans executed in dependency order.

Every robot publishes on the fleet channel (:mod:`acodwa_env.fleet`) its cell, its goal cell,
when its task began and how far along its plan it is. A fleet server, one per episode, reads
these messages and replans the whole fleet (:class:`PrioritizedPlanner`) when a goal changes,
a robot joins or leaves, or every ``replan_every`` control steps. A robot then drives from
cell to cell of its plan, and enters the next cell only when every robot that the plan sends
through that cell earlier has left it. This is the execution rule of action dependency graphs
(Hönig et al. 2019): a robot that is late (stopped by a worker, pushed) delays the robots after
it instead of meeting them. Workers are not coordinated: a robot stops when its lidar sees
anything close ahead.

The policy never reads the simulator's state of other robots: only what they published.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.fleet import FleetChannel
from acodwa_env.geometry import wrap_angle
from acodwa_env.grid import Cell, OccupancyGrid
from acodwa_env.kinematics import DriveLimits, encode_action
from acodwa_env.policy import EpisodeContext
from baselines.fleet.prioritized import FleetTask, PrioritizedPlanner, Priority


class FleetServer:
    """Replans the fleet from the channel's messages and answers dependency questions.

    Args:
        grid: the floor plan.
        window: plan window, steps.
        priority: ``"task_age"`` or ``"robot_id"``.
        replan_every: control steps between periodic replans.
    """

    def __init__(
        self, grid: OccupancyGrid, *, window: int, priority: Priority, replan_every: int
    ) -> None:
        self.planner = PrioritizedPlanner(grid, window=window, priority=priority)
        self.replan_every = replan_every
        self.plans: dict[int, list[Cell]] = {}
        self.version = 0
        self._step = -1
        self._planned_at = -(10**9)
        self._basis: dict[int, Cell] = {}

    def update(self, channel: FleetChannel, step: int) -> None:
        """Replans, at most once per control step, if the published tasks call for it."""
        if step == self._step:
            return
        self._step = step
        board = channel.read()
        tasks = {
            int(m["robot"]): FleetTask(
                tuple(m["cell"]),
                tuple(m["goal"]),
                int(m["task_start"]),
                tuple(tuple(c) for c in m["cells"] if tuple(c) != tuple(m["cell"])),
            )
            for m in board.values()
            if m.get("step", -1) >= step - 1
        }
        goals = {r: t.goal for r, t in tasks.items()}
        due = step - self._planned_at >= self.replan_every
        if goals != self._basis or due:
            self.plans = self.planner.plan(_unique_cells(tasks), t0=0)
            self._basis = goals
            self._planned_at = step
            self.version += 1

    def may_enter(self, robot: int, index: int, board: Mapping[str, Mapping[str, Any]]) -> bool:
        """Whether ``robot`` may go to cell ``index`` of its plan now (the dependency rule)."""
        cell = self.plans[robot][index]
        for m in board.values():
            other = int(m["robot"])
            if other == robot or m.get("version") != self.version:
                continue
            if any(tuple(c) == cell for c in m["cells"]):
                return False
            plan = self.plans.get(other)
            if plan is None:
                continue
            done = int(m["progress"])
            # every earlier visit of the other robot to this cell must be over
            if any(plan[s] == cell for s in range(done, min(index, len(plan)))):
                return False
        return True


def _unique_cells(tasks: Mapping[int, FleetTask]) -> dict[int, FleetTask]:
    """Drops the later robot of two that report one cell (one is between cells): it waits."""
    seen: set[Cell] = set()
    out: dict[int, FleetTask] = {}
    for r in sorted(tasks):
        if tasks[r].cell not in seen:
            seen.add(tasks[r].cell)
            out[r] = tasks[r]
    return out


class FleetPolicy:
    """One robot of the coordinated fleet (``fleet_prioritized`` in the registry).

    Args:
        window: plan window, steps (cells).
        priority: ``"task_age"`` (older task first) or ``"robot_id"``.
        replan_every: control steps between periodic replans.
        v_max: cruise speed, m/s.
        arrive_radius: distance at which a plan cell on a straight run counts as reached, m.
        turn_radius: the same where the path turns (the robot turns on the cell's centre), m.
        stop_distance: free range needed ahead of the footprint's front, m (workers).
    """

    def __init__(
        self,
        *,
        window: int = 20,
        priority: Priority = "task_age",
        replan_every: int = 50,
        v_max: float = 1.0,
        arrive_radius: float = 0.3,
        turn_radius: float = 0.08,
        stop_distance: float = 0.35,
    ) -> None:
        if not (v_max > 0 and arrive_radius > 0 and stop_distance >= 0 and replan_every >= 1):
            raise ConfigError(
                "need v_max > 0, arrive_radius > 0, stop_distance >= 0, replan_every >= 1; got "
                f"{v_max}, {arrive_radius}, {stop_distance}, {replan_every}"
            )
        self.window, self.priority, self.replan_every = window, priority, replan_every
        self.v_max, self.arrive_radius, self.turn_radius = v_max, arrive_radius, turn_radius
        self.stop_distance = stop_distance
        self.waiting_steps = 0

    def reset(self, context: EpisodeContext, *, seed: int | None = None) -> None:
        """Joins the episode's fleet channel and its server."""
        if context.fleet is None:
            raise ConfigError(
                "the fleet policies need the fleet channel: set fleet_channel: true in the env "
                "config (the channel is opt-in so that the paper comparison stays sensors-only)"
            )
        self.context = context
        self.channel = context.fleet
        self.grid = context.layout.grid
        self.robot = int(context.agent.rsplit("_", 1)[-1])
        self.limits: DriveLimits = context.robot.limits
        self.server = self.channel.service(
            "fleet_prioritized",
            lambda: FleetServer(
                self.grid,
                window=self.window,
                priority=self.priority,
                replan_every=self.replan_every,
            ),
        )
        self.step = 0
        self.goal_cell: Cell | None = None
        self.task_start = 0
        self.version = -1
        self.progress = 0
        self.waiting_steps = 0
        self.longest_wait = 0
        self._wait_run = 0
        self._covered: list[Cell] = []
        front = np.abs(wrap_angle(context.ray_angles)) <= math.radians(40)
        self._front = np.asarray(front, dtype=bool)
        self._front_clear = 0.5 * context.robot.length + self.stop_distance

    def act(self, observation: Mapping[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        """Publishes, lets the server replan, and drives towards the next allowed plan cell."""
        pose = np.asarray(observation["pose"], dtype=np.float64)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        g = np.asarray(observation["goal"], dtype=np.float64)
        goal = pose[:2] + np.array([c * g[0] - s * g[1], s * g[0] + c * g[1]])
        goal_cell = self.grid.world_to_cell(float(goal[0]), float(goal[1]))
        if goal_cell != self.goal_cell:
            self.goal_cell, self.task_start = goal_cell, self.step
        cell = self.grid.world_to_cell(float(pose[0]), float(pose[1]))
        self._covered = self._footprint_cells(pose, cell)
        self._publish(cell)
        self.server.update(self.channel, self.step)
        self.step += 1
        if self.server.version != self.version:
            self.version, self.progress = self.server.version, 0
        plan = self.server.plans.get(self.robot)
        if not plan:
            self._publish(cell)
            return self._command(0.0, 0.0)
        while True:  # pass every plan cell already reached
            nxt = self._next_after(plan, self.progress)
            if nxt is None:  # the end of the plan: settle on the goal itself
                self._publish(cell)
                return self._drive(pose, goal, observation, final=True)
            target = np.array(self.grid.cell_to_world(plan[nxt]))
            after = self._next_after(plan, nxt)
            straight = after is not None and _direction(plan[self.progress], plan[nxt]) == (
                _direction(plan[nxt], plan[after])
            )
            # pass straight through; stop on the centre where the path turns, since turning in
            # place off the centre sweeps the footprint's corners towards the shelves
            radius = self.arrive_radius if straight else self.turn_radius
            if np.hypot(*(target - pose[:2])) >= radius:
                break
            self.progress = nxt
        self._publish(cell)
        if not self.server.may_enter(self.robot, nxt, self.channel.read()):
            self.waiting_steps += 1
            self._wait_run += 1
            self.longest_wait = max(self.longest_wait, self._wait_run)
            return self._command(0.0, 0.0)
        self._wait_run = 0
        last = after is None and plan[nxt] == goal_cell
        return self._drive(pose, goal if last else target, observation, final=not straight)

    def stats(self) -> dict[str, Any]:
        """Dependency waits (total and longest, in steps) and the number of fleet replans."""
        return {
            "dependency_wait_steps": self.waiting_steps,
            "longest_dependency_wait_steps": self.longest_wait,
            "fleet_replans": self.server.version,
        }

    def overlay(self) -> dict[str, list[Any]]:
        """The plan ahead (reserved cells) as a polyline; a red ring while waiting on another."""
        plan = self.server.plans.get(self.robot) or []
        ahead = [self.grid.cell_to_world(c) for c in plan[self.progress :]]
        polylines = [(np.array(ahead), (40, 120, 220))] if len(ahead) >= 2 else []
        markers = []
        if self._wait_run and ahead:
            markers.append((ahead[0][0], ahead[0][1], 0.45, (220, 40, 40)))
        return {"polylines": polylines, "markers": markers}

    # ------------------------------------------------------------------ internals
    def _publish(self, cell: Cell) -> None:
        self.channel.publish(
            self.context.agent,
            robot=self.robot,
            cell=cell,
            cells=self._covered,
            goal=self.goal_cell,
            task_start=self.task_start,
            progress=self.progress,
            version=self.version,
            step=self.step,
        )

    @staticmethod
    def _next_after(plan: list[Cell], index: int) -> int | None:
        """The first plan index after ``index`` with another cell (waits are skipped)."""
        for k in range(index + 1, len(plan)):
            if plan[k] != plan[index]:
                return k
        return None

    def _footprint_cells(self, pose: NDArray[np.float64], cell: Cell) -> list[Cell]:
        """The cells under the footprint's corners (the centre's cell first)."""
        hl, hw = 0.5 * self.context.robot.length, 0.5 * self.context.robot.width
        c, s = math.cos(pose[2]), math.sin(pose[2])
        out = [cell]
        for dx, dy in ((hl, hw), (hl, -hw), (-hl, hw), (-hl, -hw)):
            x, y = pose[0] + c * dx - s * dy, pose[1] + s * dx + c * dy
            k = self.grid.world_to_cell(float(x), float(y))
            if k not in out and self.grid.is_free(k):
                out.append(k)
        return out

    def _drive(
        self,
        pose: NDArray[np.float64],
        target: NDArray[np.float64],
        observation: Mapping[str, NDArray[np.float32]],
        *,
        final: bool = False,
    ) -> NDArray[np.float32]:
        d = target - pose[:2]
        dist = float(np.hypot(*d))
        if dist < (0.05 if final else 0.02):
            return self._command(0.0, 0.0)
        alpha = float(wrap_angle(math.atan2(d[1], d[0]) - pose[2]))
        w = float(np.clip(2.5 * alpha, -self.limits.w_max, self.limits.w_max))
        if abs(alpha) > 0.5:
            return self._command(0.0, w)
        v = min(self.v_max, 1.2 * dist if final else self.v_max) * math.cos(alpha)
        lidar = np.asarray(observation["lidar"], dtype=np.float64)
        if np.any(lidar[self._front] < self._front_clear):
            v = 0.0  # something (a worker) is close ahead
        return self._command(v, w)

    def _command(self, v: float, w: float) -> NDArray[np.float32]:
        return encode_action(v, w, self.limits)


def _direction(a: Cell, b: Cell) -> tuple[int, int]:
    return (int(np.sign(b[0] - a[0])), int(np.sign(b[1] - a[1])))
