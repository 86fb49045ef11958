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
from baselines.local_controllers.critics import rectangle_point_distance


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
            if other == robot:
                continue
            if any(tuple(c) == cell for c in m["cells"]):
                return False  # covered or claimed now, whatever plan it follows
            plan = self.plans.get(other)
            if plan is None or m.get("version") != self.version:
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
        self.claim: Cell | None = None
        self.claim_index = 0
        angles = np.asarray(context.ray_angles, dtype=np.float64)
        self._cos, self._sin = np.cos(angles), np.sin(angles)
        self._reach = 0.5 * context.robot.length + self.stop_distance
        self._lane_half_width = 0.5 * context.robot.width + 0.05  # the lane of the worker stop
        self._half_length, self._half_width = 0.5 * context.robot.length, 0.5 * context.robot.width
        self._pose = np.array(context.start, dtype=np.float64)

    def act(self, observation: Mapping[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        """Publishes, lets the server replan, and drives towards the next allowed plan cell.

        Entering a cell is a claim: once allowed, the robot publishes the cell as its own and
        completes the move (the lidar stop for workers aside), so that a replan or a robot
        acting later never finds it stopped half in a cell it was not given.
        """
        pose = np.asarray(observation["pose"], dtype=np.float64)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        g = np.asarray(observation["goal"], dtype=np.float64)
        goal = pose[:2] + np.array([c * g[0] - s * g[1], s * g[0] + c * g[1]])
        goal_cell = self.grid.world_to_cell(float(goal[0]), float(goal[1]))
        if goal_cell != self.goal_cell:
            self.goal_cell, self.task_start = goal_cell, self.step
        centre = self.grid.world_to_cell(float(pose[0]), float(pose[1]))
        self._pose = pose
        self._covered = self._footprint_cells(pose, centre)
        self._publish()
        self.server.update(self.channel, self.step)
        self.step += 1
        if self.server.version != self.version:
            # the new plan starts from the published cell: the claim, if one is open
            self.version, self.progress = self.server.version, 0
            if self.claim is not None:
                self.claim_index = 0
        plan = self.server.plans.get(self.robot)
        if not plan:
            self._publish()
            return self._command(0.0, 0.0)
        if self.claim is not None:  # finish the claimed move first
            target = np.array(self.grid.cell_to_world(self.claim))
            if np.hypot(*(target - pose[:2])) >= self._radius(plan, self.claim_index):
                self._publish()
                return self._drive(pose, target, observation, final=not self._straight(plan))
            self.progress, self.claim = self.claim_index, None
        while True:  # pass every plan cell already reached
            nxt = self._next_after(plan, self.progress)
            if nxt is None:  # the end of the plan: settle on the goal itself
                self._publish()
                return self._drive(pose, goal, observation, final=True)
            target = np.array(self.grid.cell_to_world(plan[nxt]))
            if np.hypot(*(target - pose[:2])) >= self._radius(plan, nxt):
                break
            self.progress = nxt
        if not self.server.may_enter(self.robot, nxt, self.channel.read()):
            self.waiting_steps += 1
            self._wait_run += 1
            self.longest_wait = max(self.longest_wait, self._wait_run)
            self._publish()
            return self._settle(pose, plan[self.progress], observation)
        self._wait_run = 0
        self.claim, self.claim_index = plan[nxt], nxt
        self._publish()
        last = self._next_after(plan, nxt) is None and plan[nxt] == goal_cell
        final = last or not self._straight(plan)
        return self._drive(pose, goal if last else target, observation, final=final)

    def _straight(self, plan: list[Cell]) -> bool:
        """Whether the path runs straight on through the claimed cell."""
        return self._radius(plan, self.claim_index) == self.arrive_radius

    def _radius(self, plan: list[Cell], index: int) -> float:
        """Arrival radius at plan cell ``index``: wide on a straight run, tight where it turns.

        The robot passes straight through a cell, and stops on the centre where the path turns:
        turning in place off the centre sweeps the footprint's corners towards the shelves.
        """
        before = max((k for k in range(index) if plan[k] != plan[index]), default=None)
        after = self._next_after(plan, index)
        if before is None or after is None:
            return self.turn_radius
        same = _direction(plan[before], plan[index]) == _direction(plan[index], plan[after])
        return self.arrive_radius if same else self.turn_radius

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
    def _publish(self) -> None:
        """Publishes the robot's cell (its claim while it moves into one) and covered cells."""
        centre = self._covered[0] if self._covered else None
        cell = self.claim if self.claim is not None else centre
        cells = list(self._covered)
        if self.claim is not None and self.claim not in cells:
            cells.append(self.claim)
        self.channel.publish(
            self.context.agent,
            robot=self.robot,
            cell=cell,
            cells=cells,
            goal=self.goal_cell,
            task_start=self.task_start,
            progress=self.progress,
            version=self.version,
            step=self.step,
            pose=tuple(float(v) for v in self._pose),
        )

    @staticmethod
    def _next_after(plan: list[Cell], index: int) -> int | None:
        """The first plan index after ``index`` with another cell (waits are skipped)."""
        for k in range(index + 1, len(plan)):
            if plan[k] != plan[index]:
                return k
        return None

    def _settle(
        self, pose: NDArray[np.float64], cell: Cell, observation: Mapping[str, NDArray[np.float32]]
    ) -> NDArray[np.float32]:
        """Waits on the centre of the robot's own cell.

        A robot that passed a cell on a straight run would otherwise stop short of it, its tail
        in the cell behind that another robot may now enter. It creeps forward to the centre,
        and stops if the centre is behind it.
        """
        here = np.array(self.grid.cell_to_world(cell))
        ahead = (here - pose[:2]) @ np.array([math.cos(pose[2]), math.sin(pose[2])])
        if ahead > 0.03:
            return self._drive(pose, here, observation, final=True)
        return self._command(0.0, 0.0)

    def _footprint_cells(self, pose: NDArray[np.float64], cell: Cell) -> list[Cell]:
        """The cells under the footprint's corners (the centre's cell first)."""
        hl, hw = self._half_length, self._half_width
        c, s = math.cos(pose[2]), math.sin(pose[2])
        out = [cell]
        for dx, dy in ((hl, hw), (hl, -hw), (-hl, hw), (-hl, -hw)):
            x, y = pose[0] + c * dx - s * dy, pose[1] + s * dx + c * dy
            k = self.grid.world_to_cell(float(x), float(y))
            if k not in out and self.grid.is_free(k):
                out.append(k)
        return out

    def _moving_obstacle_ahead(self, pose: NDArray[np.float64], lidar: NDArray[np.float64]) -> bool:
        """Whether a lidar hit that is not on the floor plan lies in the lane just ahead.

        Shelves in the lane are expected (a plan cell next to a shelf): a hit counts only if the
        point 2 cm beyond it is free on the floor plan, so it is a worker, a cart or a robot.
        """
        x, y = lidar * self._cos, lidar * self._sin
        lane = np.flatnonzero((x > 0) & (x < self._reach) & (np.abs(y) < self._lane_half_width))
        c, s = math.cos(pose[2]), math.sin(pose[2])
        for i in lane:
            r = lidar[i] + 0.02
            px = pose[0] + r * (c * self._cos[i] - s * self._sin[i])
            py = pose[1] + r * (s * self._cos[i] + c * self._sin[i])
            if self.grid.is_free(self.grid.world_to_cell(float(px), float(py))):
                return True
        return False

    def _free_to_turn(self, pose: NDArray[np.float64]) -> bool:
        """Whether no other robot's published footprint reaches into a turn in place's circle.

        A robot that stands off its cell's centre can reach into it; it moves on first.
        """
        sweep = math.hypot(self._half_length, self._half_width)
        here = pose[:2][None]
        for agent, m in self.channel.read().items():
            if agent == self.context.agent or "pose" not in m:
                continue
            x, y, th = (np.array([v]) for v in m["pose"])
            d = rectangle_point_distance(x, y, th, here, self._half_length, self._half_width)
            if float(d[0]) < sweep + 0.03:
                return False
        return True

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
            if not self._free_to_turn(pose):
                return self._command(0.0, 0.0)
            return self._command(0.0, w)
        v = min(self.v_max, 1.2 * dist if final else self.v_max) * math.cos(alpha)
        lidar = np.asarray(observation["lidar"], dtype=np.float64)
        if self._moving_obstacle_ahead(pose, lidar):
            v = 0.0  # something (a worker) stands in the lane just ahead
        return self._command(v, w)

    def _command(self, v: float, w: float) -> NDArray[np.float32]:
        return encode_action(v, w, self.limits)


def _direction(a: Cell, b: Cell) -> tuple[int, int]:
    return (int(np.sign(b[0] - a[0])), int(np.sign(b[1] - a[1])))
