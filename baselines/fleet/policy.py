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
from collections.abc import Collection, Mapping
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.fleet import FleetChannel
from acodwa_env.geometry import wrap_angle
from acodwa_env.grid import Cell, OccupancyGrid
from acodwa_env.kinematics import DriveLimits, encode_action
from acodwa_env.policy import EpisodeContext
from baselines.fleet.planning_grid import nearest_free, planning_grid
from baselines.fleet.prioritized import BLOCKED, FleetTask, PrioritizedPlanner, Priority
from baselines.fleet.route import RouteShape, route_shape
from baselines.local_controllers.critics import rectangle_point_distance

#: Poses (x, y, heading) of robots as published on the fleet channel.
Poses = list[tuple[float, float, float]]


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
        #: robots planned from another cell than the one they reported (two shared a cell)
        self.moved: dict[int, Cell] = {}
        self.version = 0
        self._step = -1
        self._planned_at = -(10**9)
        self._basis: tuple[dict[int, Cell], set[Cell], dict[str, int], set[int]] = (
            {},
            set(),
            {},
            set(),
        )

    def update(self, channel: FleetChannel, step: int) -> None:
        """Replans, at most once per control step, if the published tasks call for it.

        A replan is due when a goal changes, a robot joins or leaves, the cells that robots
        report blocked by a worker change, a robot backed off from a worker (it counts its
        back-offs), a robot's wait reaches the planner's ``promote_after`` (it is then planned
        first), or ``replan_every`` steps have passed. A robot that
        stopped publishing (finished, parked where it stands) blocks the cells it last covered.
        """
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
                tuple(tuple(c) for c in m["committed"]),
                int(m.get("waited", 0)),
                not m.get("moving", False),
            )
            for m in board.values()
            if m.get("step", -1) >= step - 1
        }
        goals = {r: t.goal for r, t in tasks.items()}
        board_cells = {r: t.cell for r, t in tasks.items()}
        blocked: set[Cell] = {
            (int(c[0]), int(c[1]))
            for m in board.values()
            if m.get("step", -1) >= step - 1
            for c in m["blocked"]
        }
        # a robot that stopped publishing (it finished and is parked) stays where it was
        parked = parked_cells(board, step)
        blocked |= parked
        # a back-off (a new cell) or a wait that reaches the promotion asks for a new plan
        backoffs = {r: int(m.get("backoffs", 0)) for r, m in board.items()}
        promoted = {r for r, t in tasks.items() if t.waited >= self.planner.promote_after}
        due = step - self._planned_at >= self.replan_every
        if (goals, blocked, backoffs, promoted) != self._basis or due:
            tasks = _distinct_cells(tasks, self.planner.grid, blocked)
            self.moved = {r: t.cell for r, t in tasks.items() if t.cell != board_cells[r]}
            self.plans = self.planner.plan(
                tasks, t0=0, blocked=sorted(blocked), parked=sorted(parked)
            )
            self._basis = (goals, blocked, backoffs, promoted)
            self._planned_at = step
            self.version += 1

    def may_enter(self, robot: int, index: int, board: Mapping[str, Mapping[str, Any]]) -> bool:
        """Whether ``robot`` may go to cell ``index`` of its plan now (the dependency rule)."""
        return self.holder(robot, index, board) is None

    def holder(self, robot: int, index: int, board: Mapping[str, Mapping[str, Any]]) -> int | None:
        """The robot that keeps ``robot`` out of cell ``index`` of its plan now, if any.

        A robot keeps it out while it covers or claims the cell, or while its plan visits the
        cell earlier and that visit is not over.
        """
        cell = self.plans[robot][index]
        for m in board.values():
            other = int(m["robot"])
            if other == robot:
                continue
            if any(tuple(c) == cell for c in m["cells"]):
                return other  # covered or claimed now, whatever plan it follows
            plan = self.plans.get(other)
            if plan is None or m.get("version") != self.version:
                continue
            done = int(m["progress"])
            # every earlier visit of the other robot to this cell must be over
            if any(plan[s] == cell for s in range(done, min(index, len(plan)))):
                return other
        return None


def parked_cells(board: Mapping[str, Mapping[str, Any]], step: int) -> set[Cell]:
    """The cells of the robots that stopped publishing before step ``step - 1``.

    A robot that finished stays parked where it stands and publishes no more; the cells it
    last covered are held for good (the server's ``parked`` cells of the planner).
    """
    return {
        (int(c[0]), int(c[1]))
        for m in board.values()
        if m.get("step", -1) < step - 1
        for c in m["cells"]
    }


def _distinct_cells(
    tasks: Mapping[int, FleetTask], grid: OccupancyGrid, blocked: Collection[Cell]
) -> dict[int, FleetTask]:
    """Gives every robot its own cell: of two that report one cell, the later moves over.

    Two robots can stand in one planning cell (robots placed 0.5 m apart on a 0.5 m floor plan
    share a 1 m block). The lower id keeps the cell. The other, if it has no claims ahead,
    takes a cell its footprint covers that no other robot reports, covers or claims and no
    worker blocks (its shared cell stays among the cells it covers); it is then planned like
    every robot, and the plans of the others avoid it. Only a robot with no such cell is left
    out of the plan (it waits until the cell is its own).
    """
    out: dict[int, FleetTask] = {}
    for r in sorted(tasks):
        t = tasks[r]
        if t.cell not in {o.cell for o in out.values()}:
            out[r] = t
            continue
        others = {
            c
            for k, o in tasks.items()
            if k != r
            for c in (o.cell, *o.also, *o.committed, *(out[k].also if k in out else ()))
        } | {o.cell for o in out.values()}
        spare = [c for c in t.also if grid.is_free(c) and c not in others and c not in blocked]
        if spare and not t.committed:
            also = tuple(c for c in (t.cell, *t.also) if c != spare[0])
            out[r] = replace(t, cell=spare[0], also=also)
    return out


class FleetPolicy:
    """One robot of the coordinated fleet (``fleet_prioritized`` in the registry).

    The robot holds a *claim* on the cells just ahead of it on its plan (a movement authority):
    it claims the next cell when the dependency rule allows it and the claimed stretch is
    shorter than ``claim_ahead``, and drives through the claimed cells without stopping, on
    quarter arcs where they turn (:mod:`baselines.fleet.route`). Its speed is capped so that it
    can always stop on the centre of its last claimed cell, so a refused claim costs a stop there
    and never a footprint in a cell it was not given. It turns in place only where the heading
    change requires it: at the start, at a reversal, or when it stopped on a turn cell because
    the cell after the turn was not yet free.

    Args:
        window: plan window, steps (cells).
        priority: ``"task_age"`` (older task first) or ``"robot_id"``.
        replan_every: control steps between periodic replans.
        v_max: cruise speed, m/s.
        v_arc: speed on a turn's arc, m/s.
        claim_ahead: how far ahead of its cell's centre a robot claims cells, m.
        decel: the braking deceleration the speed profile plans with, m/s² (below the drive's).
        turn_radius: distance from a cell centre within which a robot turns in place, m.
        stop_distance: free range needed ahead of the footprint's front at standstill, m
            (workers); the braking distance at the current speed is added.
        worker_patience: control steps stopped for a worker before the robot reports the
            worker's cell blocked to the server (which then plans around it), and backs off
            where the worker stands in its own cell; the report stands as long again after
            the standoff ends.
    """

    def __init__(
        self,
        *,
        window: int = 20,
        priority: Priority = "task_age",
        replan_every: int = 50,
        v_max: float = 1.5,
        v_arc: float = 0.75,
        claim_ahead: float = 2.0,
        decel: float = 0.7,
        turn_radius: float = 0.08,
        stop_distance: float = 0.35,
        worker_patience: int = 20,
    ) -> None:
        if not (isinstance(window, int) and not isinstance(window, bool) and window >= 1):
            raise ConfigError(f"window must be an integer >= 1 step, got {window!r}")
        positive = v_max > 0 and v_arc > 0 and claim_ahead > 0 and decel > 0 and turn_radius > 0
        if not (positive and stop_distance >= 0 and replan_every >= 1):
            raise ConfigError(
                "need v_max, v_arc, claim_ahead, decel, turn_radius > 0, stop_distance >= 0 and "
                f"replan_every >= 1; got {v_max}, {v_arc}, {claim_ahead}, {decel}, {turn_radius}, "
                f"{stop_distance}, {replan_every}"
            )
        self.window, self.priority, self.replan_every = window, priority, replan_every
        self.v_max, self.v_arc, self.claim_ahead, self.decel = v_max, v_arc, claim_ahead, decel
        self.turn_radius, self.stop_distance = turn_radius, stop_distance
        self.worker_patience = worker_patience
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
        self.floor = context.layout.grid
        # cells that hold the robot at any heading (docs/planners.md, "Fleet coordination")
        self.grid = planning_grid(self.floor, math.hypot(context.robot.length, context.robot.width))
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
        self.waiting_steps = 0
        #: who refused the robot's next claim this step: a robot id, BLOCKED (a cell it reported
        #: blocked by a worker) or None
        self.waiting_on: int | None = None
        self.longest_wait = 0
        self._wait_run = 0
        self._parked_leg = False  # driving the last stretch to a goal beside a parked robot
        self.phase = "no_plan"
        self.phase_steps: dict[str, int] = {}
        angles = np.asarray(context.ray_angles, dtype=np.float64)
        self._cos, self._sin = np.cos(angles), np.sin(angles)
        #: the angle between neighbouring rays (the smallest), rad
        self._ray_step = float(np.min(np.abs(np.diff(angles)))) if len(angles) > 1 else math.pi
        self._lane_half_width = 0.5 * context.robot.width + 0.05  # the lane of the worker stop
        self._half_length, self._half_width = 0.5 * context.robot.length, 0.5 * context.robot.width
        self._pose = np.array(context.start, dtype=np.float64)
        self._moving = False  # measured motion at the last decision (published)
        self._goal = self._pose[:2].copy()
        start = nearest_free(self.grid, float(context.start[0]), float(context.start[1]))
        #: the claimed cells, the robot's own first, each with its index in the plan
        self.route: list[tuple[Cell, int]] = [(start, 0)]
        self._behind: Cell | None = None  # the cell the robot drove out of last
        self._covered: list[Cell] = [start]
        self._turning = False
        self._turn_now = self._turn_published = False  # commanded a turn in place this step
        self._spin = 0.0
        self._lidar = np.full(len(context.ray_angles), np.inf)
        self._worker_run = 0
        self.blocked: list[Cell] = []
        self._blocked_at = -(10**9)
        self._replan_after = -1  # after a back-off: no plan of this version or older is taken
        #: standoffs with a worker in which the robot backed off (turned and drove away)
        self.backoffs = 0
        #: manoeuvres started: a short turn and straight run that free a turn or a lane held by
        #: the robot's own body (a neighbour's footprint or a worker beside it)
        self.manoeuvres = 0
        #: the manoeuvre under way: its turn's heading, the point its run ends on, the heading
        #: its last turn faces (towards the held target); and its stage (0, 1, 2)
        self._manoeuvre: tuple[float, float, float, float] | None = None
        self._manoeuvre_stage = 0
        self._manoeuvre_floors = (TURN_CLEARANCE, WORKER_CLEARANCE)
        self._held_run = 0
        self._held_target: NDArray[np.float64] | None = None
        self._held_shape: RouteShape | None = None  # the route driven when held, if any

    @property
    def progress(self) -> int:
        """The plan index of the robot's cell (the visits before it are over)."""
        return self.route[0][1]

    def act(self, observation: Mapping[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        """Publishes, lets the server replan, claims what it may, and drives the claimed cells."""
        self.waiting_on = None
        v_now, w_now = (float(v) for v in np.asarray(observation["velocity"])[:2])
        self._moving = abs(v_now) > 0.05 or abs(w_now) > 0.1  # published: see FleetTask.standing
        pose = np.asarray(observation["pose"], dtype=np.float64)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        g = np.asarray(observation["goal"], dtype=np.float64)
        goal = pose[:2] + np.array([c * g[0] - s * g[1], s * g[0] + c * g[1]])
        goal_cell = nearest_free(self.grid, float(goal[0]), float(goal[1]))
        if goal_cell != self.goal_cell:
            self.goal_cell, self.task_start = goal_cell, self.step
        self._goal = goal
        centre = nearest_free(self.grid, float(pose[0]), float(pose[1]))
        self._pose = pose
        self._covered = self._footprint_cells(pose, centre)
        self._advance(centre)
        self._publish()
        self.server.update(self.channel, self.step)
        self.step += 1
        if self.step == 1:
            # the first step only publishes: the robots act one after another, and a claim made
            # before every robot has published its cell could take a cell another robot stands in
            return self._finish("no_plan", self._command(0.0, 0.0))
        plan = self.server.plans.get(self.robot)
        fresh = self.server.version != self.version and self.server.version > self._replan_after
        if fresh and plan:
            self._adopt(plan)
        if not plan or self.version != self.server.version:
            return self._finish("no_plan", self._command(0.0, 0.0))
        if self.step - self._blocked_at > self.worker_patience:
            # the report of a worker's cells lapses (also while the robot waits for one of them)
            self.blocked = []
        refused = self._extend_claims(plan)
        self._publish()
        speed, self._spin = v_now, w_now
        self._lidar = np.asarray(observation["lidar"], dtype=np.float64)
        if self._manoeuvre is not None:
            step = self._manoeuvre_step(pose)
            if step is not None:
                if not refused:
                    self._wait_run = 0
                return self._finish("manoeuvre", step)
        self._held_target = self._held_shape = None
        command = self._follow(pose, speed, plan, observation)
        self._watch_hold(pose, speed, refused)
        if not refused:
            self._wait_run = 0
        elif self.phase in ("stopped", "turn", "turn_guard"):
            # a wait lasts from the stop until the refused cell is granted
            self.waiting_steps += 1
            self._wait_run += 1
            self.longest_wait = max(self.longest_wait, self._wait_run)
            return self._finish("dependency_wait", command)
        return self._finish(self.phase, command)

    # ------------------------------------------------------------------ claims
    def _advance(self, centre: Cell) -> None:
        """Drops the claimed cell the robot's centre has driven out of.

        One per step: a route that comes back through a cell is driven through in order.
        """
        if len(self.route) > 1 and self.route[1][0] == centre:
            self._behind = self.route[0][0]
            del self.route[0]

    def _adopt(self, plan: list[Cell]) -> None:
        """Takes a new plan: it starts with the cells already claimed (the server planned them)."""
        self.version = self.server.version
        here = self.route[0][0]
        k = plan.index(here) if here in plan[: len(self.route) + 2] else 0
        if self.server.moved.get(self.robot) == plan[0]:
            k = 0  # planned from a cell of its footprint (another robot kept the one it reported)
        claimed = len(self.route)
        self.route = [(plan[i], i) for i in range(k, min(k + claimed, len(plan)))]
        self.route = [
            item for j, item in enumerate(self.route) if j == 0 or item[0] != self.route[j - 1][0]
        ]

    def _extend_claims(self, plan: list[Cell]) -> bool:
        """Claims plan cells ahead up to ``claim_ahead``; True if the next one was refused."""
        res = self.grid.resolution
        while (len(self.route) - 1) * res < self.claim_ahead:
            nxt = self._next_after(plan, self.route[-1][1])
            if nxt is None:
                return False
            if plan[nxt] in self.blocked:
                self.waiting_on = BLOCKED
                return True
            holder = self.server.holder(self.robot, nxt, self.channel.read())
            if holder is not None:
                self.waiting_on = holder
                return True
            self.route.append((plan[nxt], nxt))
        return False

    # ------------------------------------------------------------------ driving
    def _follow(
        self,
        pose: NDArray[np.float64],
        speed: float,
        plan: list[Cell],
        observation: Mapping[str, NDArray[np.float32]],
    ) -> NDArray[np.float32]:
        """Drives along the claimed cells; sets :attr:`phase`."""
        if self._parked_leg:  # on the way to a goal beside a parked robot (it may leave the cell)
            at_end = self._next_after(plan, self.route[-1][1]) is None and len(self.route) == 1
            if at_end and self.goal_cell in self._parked_cells():
                return self._final_leg(pose, beside_parked=True)
            self._parked_leg = False
        cells = [cell for cell, _ in self.route]
        if self._behind is not None and self._behind not in cells:
            cells = [self._behind, *cells]
        cells = [c for j, c in enumerate(cells) if j == 0 or c != cells[j - 1]]
        centres = np.array([self.grid.cell_to_world(cell) for cell in cells])
        shape = route_shape(
            centres, radius=0.5 * self.grid.resolution, v_max=self.v_max, v_arc=self.v_arc
        )
        k = shape.project(pose[:2])
        left = shape.remaining(k)
        end = shape.points[-1]
        if left < 0.03 or float(np.hypot(*(end - pose[:2]))) < self.turn_radius:
            # on the stop point: face the plan's next cell while waiting for it
            nxt = self._next_after(plan, self.route[-1][1])
            if nxt is None and self.route[-1][0] == self.goal_cell:
                return self._final_leg(pose)
            if nxt is None and len(self.route) == 1 and self._goal_beside_parked(pose):
                self._parked_leg = True
                return self._final_leg(pose, beside_parked=True)
            if nxt is None or len(self.route) > 1:
                self.phase = "stopped"
                return self._command(0.0, 0.0)
            toward = np.array(self.grid.cell_to_world(plan[nxt]))
            return self._turn_towards(pose, toward, aligned="stopped")
        look = max(0.35, 0.6 * max(speed, 0.0))  # pure pursuit: a longer look at speed
        carrot = _carrot(shape, k, look)
        self._held_shape = shape
        d = carrot - pose[:2]
        alpha = float(wrap_angle(math.atan2(d[1], d[0]) - pose[2]))
        standing = speed < 0.05 and abs(alpha) > 0.15  # set off aligned
        if abs(alpha) > 0.6 or standing or (self._turning and abs(alpha) > 0.05):
            if speed > 0.05:  # brake before turning in place
                self.phase = "turn"
                return self._command(0.0, 0.0)
            return self._turn_towards(pose, carrot, aligned="turn")
        self._turning = False
        v = min(shape.speed_limit(k, self.decel), self.v_max)
        v = min(v, float(np.hypot(*(end - pose[:2]))) * 2.0) * max(math.cos(alpha), 0.0)
        w = 2.0 * max(speed, v, 0.2) * math.sin(alpha) / max(float(np.hypot(*d)), 0.2)
        w = math.copysign(min(abs(w), self._stoppable_spin(alpha)), w)
        self.phase = "arc" if shape.cap[k] < self.v_max else "drive"
        lidar = np.asarray(observation["lidar"], dtype=np.float64)
        seen = self._moving_obstacle_ahead(pose, lidar, max(speed, 0.0), alpha)
        self._worker_run = self._worker_run + 1 if seen is not None else 0
        if seen is not None:
            v = 0.0  # something (a worker) stands in the lane just ahead
            self.phase = "worker_stop"
            self._held_target = carrot
            if self._worker_run >= self.worker_patience and speed < 0.05:
                self._standoff(pose, seen, plan)
        return self._command(v, float(np.clip(w, -self.limits.w_max, self.limits.w_max)))

    def _standoff(self, pose: NDArray[np.float64], seen: list[Cell], plan: list[Cell]) -> None:
        """A worker and the robot wait for each other: report the worker, give up, back off.

        The robot reports the worker's cells blocked, so that the server plans around them, and
        gives up its claims ahead. A worker waits while a robot stands ahead of it, so where the
        worker stands in the robot's own cell (the robot cannot reach the cell's centre to turn
        off) the robot also backs off: it takes the neighbour cell on its side of the centre
        (the cell it came from) as its cell, to turn in place where it stands and drive away on
        the next plan, if that cell is free of other robots and the turn sweeps no shelf and no
        robot. The report is kept for
        ``worker_patience`` steps after the last standoff step, so that the next plan does not
        lead straight back into the worker.
        """
        del self.route[1:]
        here = self.route[0][0]
        self.blocked = [k for k in seen if k != here] or self._next_cells(plan, 1)
        reach = math.hypot(self._half_length, self._half_width) + 0.05
        if here in seen and self._sweep_is_clear(pose) and not self._worker_within(pose, reach):
            # the worker stands in the robot's own cell, in the lane to the next one, and out of
            # the turning circle: the next plan leaves the cell another way (the robot can turn
            # where it stands)
            self.blocked += [k for k in self._next_cells(plan, 1) if k not in self.blocked]
        self._blocked_at = self.step
        # the neighbour cell on the side of the cell's centre where the robot stands
        off = np.asarray(pose[:2]) - np.array(self.grid.cell_to_world(here))
        axis = int(np.argmax(np.abs(off)))
        if here not in seen or abs(off[axis]) < 0.15 * self.grid.resolution:
            return
        step = int(np.sign(off[axis]))
        behind = (here[0] + step, here[1]) if axis == 0 else (here[0], here[1] + step)
        if behind in seen or not self.grid.is_free(behind):
            return
        others = (
            tuple(c)
            for m in self.channel.read().values()
            if int(m["robot"]) != self.robot
            for c in m["cells"]
        )
        if behind in set(others) or not self._sweep_is_clear(pose):
            return
        self.blocked = [*self.blocked, here] if here not in self.blocked else self.blocked
        self.route = [(behind, 0)]
        self._behind = None
        self.backoffs += 1  # published: the server replans from the new cell
        self._worker_run = 0
        self._replan_after = self.server.version  # the plans up to it start from the old cell
        self._publish()

    # ------------------------------------------------------------------ held by its own body
    def _watch_hold(self, pose: NDArray[np.float64], speed: float, refused: bool) -> None:
        """Counts the steps the robot's own body holds it; then it looks for a manoeuvre.

        Held: stopped in ``turn_guard`` (its turn would sweep into a neighbour's footprint, and
        it cannot creep) or in ``worker_stop`` (a worker in its lane), while its next cell is
        granted or it has claimed a cell ahead that it cannot reach (a refused cell with nothing
        claimed before it is a dependency wait, not a hold: the robot stands on its stop point).
        Two robots placed 0.7 m apart diagonally can hold each other's turns while the one that
        could manoeuvre away has its claimed cell ahead and the cell after it refused (it waits
        for the other's cell). After ``HOLD_STEPS`` held
        and standing still it plans a manoeuvre (:meth:`_plan_manoeuvre`), and again every
        ``HOLD_RETRY`` steps while none is found.
        """
        # a refused cell further on: held all the same if a claimed cell ahead is out of reach
        granted = not refused or len(self.route) > 1
        held = self._held_target is not None and granted
        held = held and self.phase in ("turn_guard", "worker_stop")
        self._held_run = self._held_run + 1 if held else 0
        if self._held_run < HOLD_STEPS or (self._held_run - HOLD_STEPS) % HOLD_RETRY:
            return
        if abs(speed) > 0.02 or abs(self._spin) > 0.05 or self._held_target is None:
            return
        found = self._plan_manoeuvre(pose, self._held_target)
        if found is not None:
            self._manoeuvre, self._manoeuvre_stage = found[:4], 0
            self._manoeuvre_floors = found[4:]
            self.manoeuvres += 1

    def _plan_manoeuvre(
        self, pose: NDArray[np.float64], target: NDArray[np.float64]
    ) -> tuple[float, float, float, float, float, float] | None:
        """The cheapest turn in place and straight run after which the robot is no longer held.

        Candidates: a turn by ``beta`` (0 to ±π, every ``MANOEUVRE_TURN_STEP``), then a straight
        run by ``d`` along the new heading (up to ``MANOEUVRE_RUN`` m ahead; also back where the
        drive can reverse), cost ``MANOEUVRE_TURN_COST * |beta| + |d|``. The turn must pass the
        checks of a turn in place, and keep clear of the workers on the lidar; the run, over its
        whole length, must keep its clearance from the shelves, the other robots' published
        footprints and the workers, stay out of the cells that another robot covers or claims,
        and end in a cell the robot holds. Where it ends, the turn towards ``target`` must be
        clear and the lane towards it free of workers; the run must end farther from the workers
        than it starts (2 cm, or ``WORKER_CLEARANCE``), and the turn there must not bring them
        closer. Returns the turn's heading, the run's end (x, y), the heading towards
        ``target`` and the least gaps to keep to the robots and the workers; or None.
        """
        if self._neighbour_turns(pose):
            return None
        robots = self._robot_poses(pose, within=2.5)
        workers = self._worker_points(pose, 2.0)
        gaps = self._gaps(pose[None], robots, workers)
        floors = (min(TURN_CLEARANCE, gaps[0]) - 1e-3, min(WORKER_CLEARANCE, gaps[1]) - 1e-3)
        taken = self._cells_of_others()
        mine = self._cells_held(pose)
        n_turn = int(math.pi / MANOEUVRE_TURN_STEP)
        n_run = round(MANOEUVRE_RUN / MANOEUVRE_RUN_STEP)
        runs = range(-n_run if self.limits.v_min < 0.0 else 0, n_run + 1)
        candidates = sorted(
            (MANOEUVRE_TURN_COST * abs(kb) * MANOEUVRE_TURN_STEP + abs(kd) * MANOEUVRE_RUN_STEP,
             kb, kd)
            for kb in range(-n_turn, n_turn + 1)
            for kd in runs
            if kb or kd
        )  # fmt: skip
        # a longer turn (run) contains the shorter one: where that fails, so does it
        turn_ok: dict[int, bool] = {0: True}
        run_ok: dict[tuple[int, int], bool] = {}
        for _, kb, kd in candidates:
            beta = kb * MANOEUVRE_TURN_STEP
            if kb not in turn_ok:
                shorter = turn_ok.get(kb - (1 if kb > 0 else -1), True)
                turn_ok[kb] = shorter and self._turn_clear(pose, beta, workers, floors[1])
            if not turn_ok[kb]:
                continue
            heading = float(pose[2] + beta)
            c, s = math.cos(heading), math.sin(heading)
            d = kd * MANOEUVRE_RUN_STEP
            if (kb, kd) not in run_ok:
                if kd and not run_ok.get((kb, kd - (1 if kd > 0 else -1)), True):
                    run_ok[(kb, kd)] = False
                else:
                    u = np.linspace(0.0, d, max(2, int(abs(d) / 0.025) + 2))
                    poses = np.c_[pose[0] + u * c, pose[1] + u * s, np.full_like(u, heading)]
                    cell = self.grid.world_to_cell(float(poses[-1, 0]), float(poses[-1, 1]))
                    run_ok[(kb, kd)] = cell in mine and (
                        kd == 0 or self._run_clear(poses, robots, workers, floors, taken, mine)
                    )
            if not run_ok[(kb, kd)]:
                continue
            end = np.array([pose[0] + d * c, pose[1] + d * s, heading])
            end_gap = self._gaps(end[None], [], workers)[1]
            if self._held_shape is not None:  # where the robot will steer from there
                target = _carrot(self._held_shape, self._held_shape.project(end[:2]), 0.35)
            if end_gap < min(WORKER_CLEARANCE, gaps[1] + 0.02):
                continue  # it ends farther from the workers (not sliding along one)
            if self._unheld_at(end, target, workers, min(WORKER_CLEARANCE, end_gap) - 1e-3):
                face = math.atan2(target[1] - end[1], target[0] - end[0])
                return heading, float(end[0]), float(end[1]), face, *floors
        return None

    def _unheld_at(
        self,
        pose: NDArray[np.float64],
        target: NDArray[np.float64],
        workers: NDArray[np.float64],
        floor: float,
    ) -> bool:
        """Whether at ``pose`` the turn towards ``target`` is clear and no worker is in the lane.

        The lane towards ``target`` and the lane along the heading (the route may bend towards a
        worker still beside the robot's front).
        """
        d = target - pose[:2]
        bearing = math.atan2(d[1], d[0])
        for lane in (bearing, float(pose[2])) if len(workers) else ():
            cb, sb = math.cos(lane), math.sin(lane)
            rel = workers - pose[:2]
            x = rel[:, 0] * cb + rel[:, 1] * sb
            y = rel[:, 1] * cb - rel[:, 0] * sb
            reach = self._half_length + self.stop_distance
            if ((x > 0) & (x < reach) & (np.abs(y) < self._lane_half_width)).any():
                return False
        alpha = float(wrap_angle(bearing - pose[2]))
        if abs(alpha) < 0.05:
            return True
        return (
            self._free_to_turn(pose, alpha)
            and self._turn_misses_shelves(pose, alpha)
            and self._turn_clear(pose, alpha, workers, floor, robots_too=False)
        )

    def _turn_clear(
        self,
        pose: NDArray[np.float64],
        alpha: float,
        workers: NDArray[np.float64],
        floor: float,
        *,
        robots_too: bool = True,
    ) -> bool:
        """Whether a turn in place by ``alpha`` passes the turn's checks and misses the workers.

        The footprint at every heading the turn passes (every 0.03 rad) keeps ``floor`` from
        every worker point; with ``robots_too`` the checks of a turn in place apply as well
        (:meth:`_free_to_turn`, :meth:`_turn_misses_shelves`).
        """
        if robots_too and not (
            self._free_to_turn(pose, alpha) and self._turn_misses_shelves(pose, alpha)
        ):
            return False
        if not len(workers):
            return True
        headings = pose[2] + np.linspace(0.0, alpha, max(2, int(abs(alpha) / 0.03) + 2))
        n = np.ones_like(headings)
        gaps = rectangle_point_distance(
            n * pose[0], n * pose[1], headings, workers, self._half_length, self._half_width
        )
        return bool(gaps.min() >= floor)

    def _run_clear(
        self,
        poses: NDArray[np.float64],
        robots: Poses,
        workers: NDArray[np.float64],
        floors: tuple[float, float],
        taken: Collection[Any],
        mine: Collection[Cell],
    ) -> bool:
        """Whether the footprint at every pose of a straight run keeps clear of everything.

        Inflated by ``TURN_CLEARANCE`` it must miss the shelves and the cells another robot
        covers or claims (unless the robot holds them too); it keeps ``floors`` (robots,
        workers) from the other robots' published footprints and from the worker points.
        """
        hl, hw = self._half_length + TURN_CLEARANCE, self._half_width + TURN_CLEARANCE
        occ = np.asarray(self.floor.occupied, dtype=bool)
        res, (ox, oy) = self.floor.resolution, self.floor.origin
        for x, y, th in poses:
            pts = _outline((float(x), float(y), float(th)), hl, hw)
            ix = np.floor((pts[:, 0] - ox) / res).astype(np.int64)
            iy = np.floor((pts[:, 1] - oy) / res).astype(np.int64)
            inside = (ix >= 0) & (iy >= 0) & (ix < occ.shape[1]) & (iy < occ.shape[0])
            if not inside.all() or occ[iy, ix].any():
                return False  # a shelf
            for qx, qy in pts:
                k = self.grid.world_to_cell(float(qx), float(qy))
                if k not in mine and k in taken:
                    return False  # a cell another robot covers or claims
        robot_gap, worker_gap = self._gaps(poses, robots, workers)
        return robot_gap >= floors[0] and worker_gap >= floors[1]

    def _gaps(
        self, poses: NDArray[np.float64], robots: Poses, workers: NDArray[np.float64]
    ) -> tuple[float, float]:
        """The least gaps of the footprint at ``poses`` to the robots' footprints and workers."""
        hl, hw = self._half_length, self._half_width
        xs, ys, ths = poses[:, 0], poses[:, 1], poses[:, 2]
        robot_gap = math.inf
        for other in robots:
            mine = rectangle_point_distance(xs, ys, ths, _outline(other, hl, hw), hl, hw)
            ox, oy, oth = (np.array([v]) for v in other)
            theirs = [
                rectangle_point_distance(
                    ox, oy, oth, _outline((float(x), float(y), float(t)), hl, hw), hl, hw
                )[0]
                for x, y, t in poses
            ]
            robot_gap = min(robot_gap, float(mine.min()), min(theirs))
        worker_gap = math.inf
        if len(workers):
            worker_gap = float(rectangle_point_distance(xs, ys, ths, workers, hl, hw).min())
        return robot_gap, worker_gap

    def _worker_points(self, pose: NDArray[np.float64], radius: float) -> NDArray[np.float64]:
        """The lidar hits within ``radius`` that are neither shelves nor robots, (n, 2) points.

        As in :meth:`_worker_within`: a hit counts where the point 2 cm beyond it is free on
        the floor plan and more than 5 cm from every other robot's published footprint. Two
        hits of neighbouring rays less than ``WORKER_CHORD`` apart lie on one body: the chord
        between them is added, a point every centimetre. The 32 rays are 11° apart: a worker
        0.45 m away is hit every 9 cm, and a footprint corner that touched one measured 1.1-1.4
        cm to the nearest hit; a turn that moved the corner away from the worker came closer
        to a hit just ahead of it, and was refused, as was every other manoeuvre.
        """
        near = np.flatnonzero(self._lidar < radius)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        robots = self._robot_poses()
        hits: dict[int, tuple[float, float]] = {}
        for i in near:
            dx, dy = c * self._cos[i] - s * self._sin[i], s * self._cos[i] + c * self._sin[i]
            r = float(self._lidar[i])
            bx, by = pose[0] + (r + 0.02) * dx, pose[1] + (r + 0.02) * dy
            if not self.floor.is_free(self.floor.world_to_cell(float(bx), float(by))):
                continue  # a shelf
            if self._robot_gap(robots, float(bx), float(by)) > 0.05:
                hits[int(i)] = (pose[0] + r * dx, pose[1] + r * dy)
        out = list(hits.values())
        n = len(self._cos)
        for ray, a in hits.items():
            b = hits.get((ray + 1) % n)
            if b is None or self._ray_gap(ray, (ray + 1) % n) > 1.5 * self._ray_step:
                continue
            length = math.hypot(b[0] - a[0], b[1] - a[1])
            if length < WORKER_CHORD:
                u = np.linspace(0.0, 1.0, int(length / 0.01) + 2)[1:-1]
                out += [(a[0] + k * (b[0] - a[0]), a[1] + k * (b[1] - a[1])) for k in u]
        return np.array(out, dtype=np.float64).reshape(-1, 2)

    def _ray_gap(self, i: int, j: int) -> float:
        """The angle between rays ``i`` and ``j``, rad."""
        return abs(math.atan2(
            self._sin[j] * self._cos[i] - self._cos[j] * self._sin[i],
            self._cos[j] * self._cos[i] + self._sin[j] * self._sin[i],
        ))  # fmt: skip

    def _cells_of_others(self) -> set[tuple[Any, ...]]:
        """The cells the other robots publish on the fleet channel (covered and claimed)."""
        return {
            tuple(k)
            for agent, m in self.channel.read().items()
            if agent != self.context.agent
            for k in m["cells"]
        }

    def _cells_held(self, pose: NDArray[np.float64]) -> set[Cell]:
        """The cells a manoeuvre may use: those the robot covers, claims or reaches into.

        Reaches into: the footprint inflated by ``TURN_CLEARANCE``, where the robot stands.
        """
        hl, hw = self._half_length + TURN_CLEARANCE, self._half_width + TURN_CLEARANCE
        pts = _outline((float(pose[0]), float(pose[1]), float(pose[2])), hl, hw)
        reach = {self.grid.world_to_cell(float(x), float(y)) for x, y in pts}
        return set(self._covered) | {cell for cell, _ in self.route} | reach

    def _neighbour_turns(self, pose: NDArray[np.float64]) -> bool:
        """Whether a robot whose footprint reaches into the turning circle turns or manoeuvres."""
        sweep = math.hypot(self._half_length, self._half_width)
        for agent, m in self.channel.read().items():
            if agent == self.context.agent or "pose" not in m or not m.get("turning"):
                continue
            x, y, th = (np.array([v]) for v in m["pose"])
            d = rectangle_point_distance(
                x, y, th, pose[:2][None], self._half_length, self._half_width
            )
            if float(d[0]) < sweep + 0.03:
                return True
        return False

    def _manoeuvre_step(self, pose: NDArray[np.float64]) -> NDArray[np.float32] | None:
        """One step of the manoeuvre: the turn, the straight run, the turn towards the target.

        None once it is over.

        Every step re-checks the rest of it (a worker may step in, a robot may come closer);
        where it is no longer clear the manoeuvre ends where the robot stands. While it lasts
        the robot publishes that it turns, so that its neighbours do not turn into it.
        """
        assert self._manoeuvre is not None
        heading, gx, gy, face = self._manoeuvre
        workers = self._worker_points(pose, 2.0)
        robots = self._robot_poses(pose, within=2.5)
        floors = self._manoeuvre_floors  # the gaps it was planned with (the lidar moves on)
        for stage, goal in ((0, heading), (2, face)):
            if self._manoeuvre_stage != stage:
                continue
            rest = float(wrap_angle(goal - pose[2]))
            if abs(rest) >= 0.05 or abs(self._spin) > 0.2:
                if abs(rest) >= 0.05 and not self._turn_clear(pose, rest, workers, floors[1]):
                    return self._end_manoeuvre()
                self._turn_now = True
                w = math.copysign(self._stoppable_spin(rest), rest) if abs(rest) >= 0.05 else 0.0
                return self._command(0.0, w)
            self._manoeuvre_stage += 1
        if self._manoeuvre_stage > 2:
            self._manoeuvre = None
            self._held_run = 0
            return None
        c, s = math.cos(pose[2]), math.sin(pose[2])
        along = (gx - pose[0]) * c + (gy - pose[1]) * s
        if abs(along) < 0.02:
            self._manoeuvre_stage = 2
            return self._command(0.0, 0.0)
        taken = self._cells_of_others()
        mine = self._cells_held(pose)
        u = np.linspace(0.0, along, max(2, int(abs(along) / 0.025) + 2))
        poses = np.c_[pose[0] + u * c, pose[1] + u * s, np.full_like(u, pose[2])]
        if not self._run_clear(poses, robots, workers, floors, taken, mine):
            return self._end_manoeuvre()
        self._turn_now = True
        return self._command(math.copysign(min(CREEP_SPEED, 2.0 * abs(along)), along), 0.0)

    def _end_manoeuvre(self) -> NDArray[np.float32]:
        """Stops the manoeuvre where the robot stands (the hold is counted afresh)."""
        self._manoeuvre = None
        self._held_run = 0
        return self._command(0.0, 0.0)

    def _final_leg(
        self, pose: NDArray[np.float64], *, beside_parked: bool = False
    ) -> NDArray[np.float32]:
        """From the goal cell's centre to the goal itself, slowly: a turn, then a straight run.

        The goal of a task can lie off the planning grid (a pick-up face on a 0.5 m floor plan).
        ``beside_parked``: from the cell beside a goal whose cell a parked robot holds
        (:meth:`_goal_beside_parked`); the robot moves on only while the next 10 cm of the run
        keep clear (:meth:`_goal_run_clear`), and the phase is ``parked_goal``.
        """
        d = self._goal - pose[:2]
        dist = float(np.hypot(*d))
        if dist < 0.05:
            self.phase = "stopped"
            return self._command(0.0, 0.0)
        alpha = float(wrap_angle(math.atan2(d[1], d[0]) - pose[2]))
        if abs(alpha) > 0.15 or self._turning:
            return self._turn_towards(pose, self._goal, aligned="stopped")
        if beside_parked and not self._goal_run_clear(pose, math.atan2(d[1], d[0]), dist):
            self.phase = "stopped"
            return self._command(0.0, 0.0)
        self.phase = "parked_goal" if beside_parked else "drive"
        return self._command(min(0.3, dist), self._stoppable_spin(alpha) * math.copysign(1, alpha))

    def _parked_cells(self) -> set[Cell]:
        """The cells of the robots parked for good, as the server counts them this step."""
        return parked_cells(self.channel.read(), self.step - 1)

    def _goal_beside_parked(self, pose: NDArray[np.float64]) -> bool:
        """Whether the goal's cell is held for good by a parked robot and the goal is near.

        The planner does not plan into a cell a parked robot covers (``blocked_goals``); the
        goal itself can still be free (goals keep ``goal_spacing`` apart, but the 1 m blocks of
        a 0.5 m floor plan can put two goals in one block or a parked body into the next).
        Waiting for a robot that will never leave is no plan: the robot drives the last
        stretch on its own (:meth:`_final_leg`) when the goal is within ``PARKED_REACH``.
        """
        if float(np.hypot(*(self._goal - pose[:2]))) > PARKED_REACH:
            return False
        return self.goal_cell in self._parked_cells()

    def _goal_run_clear(self, pose: NDArray[np.float64], heading: float, dist: float) -> bool:
        """Whether the next 10 cm (at most ``dist``) along ``heading`` keep clear of everything.

        Checked as a manoeuvre's run (:meth:`_run_clear`): shelves, the other robots' published
        footprints (``TURN_CLEARANCE``), the workers on the lidar (``WORKER_CLEARANCE``) and the
        cells of the robots that still drive (a parked robot's cells are the goal's own).
        """
        u = np.linspace(0.0, min(0.1, dist), 4)[1:]
        poses = np.column_stack(
            [pose[0] + u * math.cos(heading), pose[1] + u * math.sin(heading),
             np.full(len(u), pose[2])]
        )  # fmt: skip
        robots = self._robot_poses(near=pose[:2], within=2.5)
        workers = self._worker_points(pose, 1.5)
        taken = self._cells_of_others() - self._parked_cells()
        floors = (TURN_CLEARANCE, WORKER_CLEARANCE)
        return self._run_clear(poses, robots, workers, floors, taken, self._cells_held(pose))

    def _turn_towards(
        self, pose: NDArray[np.float64], target: NDArray[np.float64], *, aligned: str
    ) -> NDArray[np.float32]:
        """Turns in place towards ``target`` (if no robot reaches into the turning circle).

        Once started, the turn goes on until the heading is within 0.05 rad of ``target``;
        :attr:`phase` is ``aligned`` when it is.
        """
        d = target - pose[:2]
        alpha = float(wrap_angle(math.atan2(d[1], d[0]) - pose[2]))
        self._turning = abs(alpha) >= 0.05 or abs(self._spin) > 0.2
        if not self._turning:
            self.phase = aligned
            return self._command(0.0, 0.0)
        if not (self._free_to_turn(pose, alpha) and self._turn_misses_shelves(pose, alpha)):
            if abs(self._spin) < 0.05 and self._creep_is_clear(pose, target):
                self.phase = "creep"  # the turn is held: creep straight on towards the target
                return self._command(CREEP_SPEED, 0.0)
            self.phase = "turn_guard"
            self._held_target = target
            return self._command(0.0, 0.0)
        self.phase = "turn"
        self._turn_now = True
        # the fastest turn that can still stop on the heading (the drive's angular deceleration)
        w = math.copysign(
            min(self.limits.w_max, math.sqrt(1.6 * self.limits.alpha * abs(alpha))), alpha
        )
        return self._command(0.0, w if abs(alpha) >= 0.05 else 0.0)

    def _creep_is_clear(self, pose: NDArray[np.float64], target: NDArray[np.float64]) -> bool:
        """Whether a robot held from turning may creep straight ahead, towards ``target``.

        Two robots placed side by side can hold each other's turns for ever (neither turns
        into the other). Driving straight on takes one out of the other's way where the target
        lies ahead of it (at least 5 cm along the heading), the lidar sees nothing in the lane
        but robots, and the footprint, over the next ``CREEP_LOOK`` metres, keeps
        ``TURN_CLEARANCE`` (or, for robots placed closer, the gap it has) from every other
        robot's published footprint and, inflated by that
        clearance, from every shelf, and out of the cells that another robot covers or claims
        (unless the robot covers or claims them itself).
        """
        c, s = math.cos(pose[2]), math.sin(pose[2])
        d = target - pose[:2]
        if float(d[0] * c + d[1] * s) < 0.05:
            return False
        hl, hw = self._half_length, self._half_width
        others = self._robot_poses(pose, within=2.0)
        taken = self._cells_of_others()
        mine = set(self._covered) | {cell for cell, _ in self.route}
        # the lidar: nothing in the lane just ahead but the robots (they are checked below)
        x = self._lidar * self._cos
        y = self._lidar * self._sin
        lane = (x > 0) & (x < hl + CREEP_LOOK + 0.1) & (np.abs(y) < hw + TURN_CLEARANCE)
        for i in np.flatnonzero(lane):
            hx, hy = pose[0] + x[i] * c - y[i] * s, pose[1] + x[i] * s + y[i] * c
            if (
                self.floor.is_free(self.floor.world_to_cell(hx, hy))
                and self._robot_gap(others, hx, hy) > 0.03
            ):
                return False  # a worker or a cart
        u = np.linspace(0.0, CREEP_LOOK, 4)
        xs, ys = pose[0] + u * c, pose[1] + u * s
        for px, py in zip(xs, ys, strict=True):
            outline = _outline((float(px), float(py), float(pose[2])), hl + TURN_CLEARANCE,
                               hw + TURN_CLEARANCE)  # fmt: skip
            for qx, qy in outline:
                if not self.floor.is_free(self.floor.world_to_cell(float(qx), float(qy))):
                    return False  # a shelf
                k = self.grid.world_to_cell(float(qx), float(qy))
                if k not in mine and k in taken:
                    return False  # a cell another robot covers or claims
        th = np.full_like(u, pose[2])
        for other in others:
            ox, oy, oth = (np.array([v]) for v in other)
            gap = np.minimum(
                rectangle_point_distance(xs, ys, th, _outline(other, hl, hw), hl, hw),
                [
                    rectangle_point_distance(
                        ox, oy, oth, _outline((float(px), float(py), float(pose[2])), hl, hw),
                        hl, hw,
                    )[0]
                    for px, py in zip(xs, ys, strict=True)
                ],
            )  # fmt: skip
            # placed closer than the clearance: creeping must not bring the two closer still
            if gap[1:].min() < min(TURN_CLEARANCE, gap[0]) - 1e-3:
                return False
        return True

    def _stoppable_spin(self, alpha: float) -> float:
        """The fastest turn that can still stop on a heading ``alpha`` away, rad/s.

        Braking the turn at 80 % of the drive's angular deceleration.
        """
        return min(self.limits.w_max, math.sqrt(1.6 * self.limits.alpha * abs(alpha)))

    def _finish(self, phase: str, command: NDArray[np.float32]) -> NDArray[np.float32]:
        if self._turn_now != self._turn_published:  # the others do not turn into this turn
            self._turn_published = self._turn_now
            self.channel.publish(self.context.agent, turning=self._turn_now)
        self._turn_now = False
        self.phase = phase
        self.phase_steps[phase] = self.phase_steps.get(phase, 0) + 1
        return command

    def stats(self) -> dict[str, Any]:
        """Dependency waits (total, longest; steps), replans, worker back-offs, phase steps.

        The phases: ``drive`` (a straight run), ``arc`` (a turn's arc, or braking for one),
        ``turn`` (turning in place), ``creep`` (straight on, slowly, while a turn is held),
        ``manoeuvre`` (a short turn and straight run that frees a held turn or lane),
        ``turn_guard`` (a turn in place held back by a robot
        reaching into its circle), ``stopped`` (on the stop point), ``parked_goal`` (the last
        stretch to a goal whose cell a parked robot holds), ``dependency_wait``
        (stopped because the next cell was refused), ``worker_stop`` and ``no_plan``.
        """
        return {
            "dependency_wait_steps": self.waiting_steps,
            "longest_dependency_wait_steps": self.longest_wait,
            "fleet_replans": self.server.version,
            "worker_backoffs": self.backoffs,
            "manoeuvres": self.manoeuvres,
            "phase_steps": dict(self.phase_steps),
        }

    def overlay(self) -> dict[str, list[Any]]:
        """The plan ahead (reserved cells) as a polyline; a red ring while waiting on another."""
        plan = self.server.plans.get(self.robot) or []
        ahead = [self.grid.cell_to_world(c) for c in plan[self.progress :]]
        polylines = [(np.array(ahead), (40, 120, 220))] if len(ahead) >= 2 else []
        markers = []
        if self._wait_run and plan:
            nxt = self._next_after(plan, self.route[-1][1])
            x, y = self.grid.cell_to_world(plan[nxt if nxt is not None else -1])
            markers.append((x, y, 0.45, (220, 40, 40)))
        return {"polylines": polylines, "markers": markers}

    # ------------------------------------------------------------------ internals
    def _publish(self) -> None:
        """Publishes the robot's cell, its claimed cells ahead, and every cell it covers or holds.

        The server plans from the cell and the claimed cells (``committed``); the other robots
        never enter ``cells``.
        """
        claimed = [cell for cell, _ in self.route]
        cells = list(self._covered) + [c for c in claimed if c not in self._covered]
        self.channel.publish(
            self.context.agent,
            robot=self.robot,
            cell=claimed[0],
            committed=claimed[1:],
            blocked=list(self.blocked),
            cells=cells,
            goal=self.goal_cell,
            task_start=self.task_start,
            progress=self.progress,
            version=self.version,
            backoffs=self.backoffs,
            waited=self._wait_run,
            moving=self._moving,
            step=self.step,
            pose=tuple(float(v) for v in self._pose),
        )

    def _next_cells(self, plan: list[Cell], n: int) -> list[Cell]:
        """The next ``n`` plan cells after the claimed ones."""
        out: list[Cell] = []
        index: int | None = self.route[-1][1]
        while len(out) < n and index is not None:
            index = self._next_after(plan, index)
            if index is not None:
                out.append(plan[index])
        return out

    @staticmethod
    def _next_after(plan: list[Cell], index: int) -> int | None:
        """The first plan index after ``index`` with another cell (waits are skipped)."""
        for k in range(index + 1, len(plan)):
            if plan[k] != plan[index]:
                return k
        return None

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

    def _moving_obstacle_ahead(
        self,
        pose: NDArray[np.float64],
        lidar: NDArray[np.float64],
        speed: float,
        bearing: float,
    ) -> list[Cell] | None:
        """The cells of a lidar hit that is not on the floor plan in the lane just ahead, if any.

        The lane runs along ``bearing`` (the direction of travel relative to the heading: on an
        arc the robot drives towards its path, not along its heading). It reaches
        ``stop_distance`` beyond the front plus the braking distance at ``speed``. The cells
        returned: the hit's, and those 0.3 and 0.6 m beyond it (a worker's body) if free.

        Shelves in the lane are expected (a plan cell next to a shelf): a hit counts only if the
        point 2 cm beyond it is free on the floor plan, so it is a worker, a cart or a robot.
        """
        cb, sb = math.cos(bearing), math.sin(bearing)
        x = lidar * (self._cos * cb + self._sin * sb)
        y = lidar * (self._sin * cb - self._cos * sb)
        reach = self._half_length + self.stop_distance + speed**2 / (2.0 * self.limits.a_brake)
        lane = np.flatnonzero((x > 0) & (x < reach) & (np.abs(y) < self._lane_half_width))
        c, s = math.cos(pose[2]), math.sin(pose[2])
        for i in lane:
            cells = []
            for r in (lidar[i] + 0.02, lidar[i] + 0.3, lidar[i] + 0.6):  # surface, and behind
                px = pose[0] + r * (c * self._cos[i] - s * self._sin[i])
                py = pose[1] + r * (s * self._cos[i] + c * self._sin[i])
                cells.append((float(px), float(py)))
            if self.floor.is_free(self.floor.world_to_cell(*cells[0])):
                planned = [self.grid.world_to_cell(*xy) for xy in cells]
                return [k for k in dict.fromkeys(planned) if self.grid.is_free(k)]
        return None

    def _sweep_is_clear(self, pose: NDArray[np.float64]) -> bool:
        """Whether a turn in place where the robot stands sweeps no shelf and no other robot.

        The turning circle (the footprint's half diagonal, plus 2 cm) must keep clear of every
        blocked cell of the floor plan and of the other robots' published footprints.
        """
        return self._circle_misses_shelves(pose) and self._free_to_turn(pose)

    def _worker_within(self, pose: NDArray[np.float64], radius: float) -> bool:
        """Whether the lidar sees a worker or a cart within ``radius`` of the centre.

        A hit counts where the point 2 cm beyond it is free on the floor plan (not a shelf) and
        more than 5 cm from every other robot's published footprint (not a robot).
        """
        near = np.flatnonzero(self._lidar < radius)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        robots = self._robot_poses()
        for i in near:
            r = float(self._lidar[i]) + 0.02
            hx = pose[0] + r * (c * self._cos[i] - s * self._sin[i])
            hy = pose[1] + r * (s * self._cos[i] + c * self._sin[i])
            if not self.floor.is_free(self.floor.world_to_cell(float(hx), float(hy))):
                continue  # a shelf
            if self._robot_gap(robots, hx, hy) > 0.05:
                return True
        return False

    def _robot_poses(self, near: NDArray[np.float64] | None = None, within: float = 2.0) -> Poses:
        """The other robots' published poses (x, y, heading), those within ``within`` of ``near``.

        Without ``near``, all of them.
        """
        out: Poses = []
        for agent, m in self.channel.read().items():
            if agent == self.context.agent or "pose" not in m:
                continue
            x, y, th = (float(v) for v in m["pose"])
            if near is None or math.hypot(x - near[0], y - near[1]) < within:
                out.append((x, y, th))
        return out

    def _robot_gap(self, robots: Poses, x: float, y: float) -> float:
        """The distance from the point (x, y) to the nearest footprint at ``robots``, m.

        Infinite without robots; negative inside a footprint.
        """
        if not robots:
            return math.inf
        at = np.asarray(robots, dtype=np.float64)
        gaps = rectangle_point_distance(
            at[:, 0], at[:, 1], at[:, 2], np.array([[x, y]]), self._half_length, self._half_width
        )
        return float(gaps.min())

    def _circle_misses_shelves(self, pose: NDArray[np.float64]) -> bool:
        """Whether the turning circle (half diagonal, plus 2 cm) keeps clear of every shelf."""
        reach = math.hypot(self._half_length, self._half_width) + 0.02
        res = self.floor.resolution
        ox, oy = self.floor.origin
        x, y = float(pose[0]), float(pose[1])
        lo = self.floor.world_to_cell(x - reach, y - reach)
        hi = self.floor.world_to_cell(x + reach, y + reach)
        for iy in range(lo[1], hi[1] + 1):
            for ix in range(lo[0], hi[0] + 1):
                if self.floor.is_free((ix, iy)):
                    continue
                # the distance from the centre to the cell's square (off the grid is blocked)
                dx = max(ox + ix * res - x, 0.0, x - ox - (ix + 1) * res)
                dy = max(oy + iy * res - y, 0.0, y - oy - (iy + 1) * res)
                if math.hypot(dx, dy) < reach:
                    return False
        return True

    def _turn_misses_shelves(self, pose: NDArray[np.float64], alpha: float) -> bool:
        """Whether a turn in place by ``alpha`` keeps ``SHELF_CLEARANCE`` from every shelf.

        A robot stopped off its cell's centre (at the cell's edge, for a worker) and sent
        another way by the next plan turns where it stands; its circle can then reach a shelf.
        The footprint is checked at the headings the turn passes, every 0.03 rad.
        """
        if self._circle_misses_shelves(pose):
            return True
        hl, hw = self._half_length + SHELF_CLEARANCE, self._half_width + SHELF_CLEARANCE
        occ = np.asarray(self.floor.occupied, dtype=bool)
        res, (ox, oy) = self.floor.resolution, self.floor.origin
        for h in pose[2] + np.linspace(0.0, alpha, max(2, int(abs(alpha) / 0.03) + 2)):
            pts = _outline((float(pose[0]), float(pose[1]), float(h)), hl, hw)
            ix = np.floor((pts[:, 0] - ox) / res).astype(np.int64)
            iy = np.floor((pts[:, 1] - oy) / res).astype(np.int64)
            inside = (ix >= 0) & (iy >= 0) & (ix < occ.shape[1]) & (iy < occ.shape[0])
            if not inside.all() or occ[iy, ix].any():
                return False
        return True

    def _free_to_turn(self, pose: NDArray[np.float64], alpha: float | None = None) -> bool:
        """Whether a turn in place keeps clear of every other robot's published footprint.

        Without ``alpha`` (a turn to any heading) no other footprint may reach into the turning
        circle (the half diagonal, plus 3 cm). With ``alpha`` only the headings the turn passes
        are checked (from the current heading by ``alpha``, the way :meth:`_turn_towards` turns):
        the footprint at each of them, every 0.03 rad, must keep ``TURN_CLEARANCE`` from the
        other footprints, and the other robot must not be turning in place itself (the robots
        act one after another, so of two that would turn at once the first turns). Two robots
        standing side by side 0.7 m apart (placed on neighbouring 0.5 m cells) reach into each
        other's circles, yet either can turn where it stands; by the circle alone neither would
        ever turn.
        """
        sweep = math.hypot(self._half_length, self._half_width)
        here = pose[:2][None]
        for agent, m in self.channel.read().items():
            if agent == self.context.agent or "pose" not in m:
                continue
            x, y, th = (np.array([v]) for v in m["pose"])
            d = rectangle_point_distance(x, y, th, here, self._half_length, self._half_width)
            if float(d[0]) >= sweep + 0.03:
                continue
            if alpha is None or m.get("turning"):
                return False  # (a robot turning there: its footprint sweeps towards this one)
            headings = pose[2] + np.linspace(0.0, alpha, max(2, int(abs(alpha) / 0.03) + 2))
            other = (float(x[0]), float(y[0]), float(th[0]))
            if self._sweep_clearance(pose, headings, other) < TURN_CLEARANCE:
                return False
        return True

    def _sweep_clearance(
        self,
        pose: NDArray[np.float64],
        headings: NDArray[np.float64],
        other: tuple[float, float, float],
    ) -> float:
        """The least distance between the footprint at ``headings`` (at ``pose``) and ``other``'s.

        Both outlines are sampled every 2 cm; each is measured against the other's rectangle.
        """
        hl, hw = self._half_length, self._half_width
        n = np.full_like(headings, 1.0)
        mine = rectangle_point_distance(
            n * pose[0], n * pose[1], headings, _outline(other, hl, hw), hl, hw
        )
        ox, oy, oth = (np.array([v]) for v in other)
        theirs = np.array(
            [
                rectangle_point_distance(
                    ox,
                    oy,
                    oth,
                    _outline((float(pose[0]), float(pose[1]), float(h)), hl, hw),
                    hl,
                    hw,
                )[0]
                for h in headings
            ]
        )
        return float(min(mine.min(), theirs.min()))

    def _command(self, v: float, w: float) -> NDArray[np.float32]:
        return encode_action(v, w, self.limits)


#: The least gap a turn in place keeps to another robot's published footprint, m.
TURN_CLEARANCE = 0.02
#: Farthest goal (m) a robot drives to on its own when a parked robot holds the goal's cell.
PARKED_REACH = 1.5
#: The least gap a turn in place keeps to a shelf, m (a turn in place about the centre moves it
#: by millimetres; 2 cm held robots at shelf-lined cells that turned there clear of the shelf).
SHELF_CLEARANCE = 0.005
#: Speed (m/s) and look-ahead (m) of a robot that creeps on while its turn is held.
CREEP_SPEED, CREEP_LOOK = 0.2, 0.15
#: The least gap a manoeuvre keeps to a worker seen on the lidar, m.
WORKER_CLEARANCE = 0.05
#: Two hits of neighbouring lidar rays closer than this lie on one worker (the chord between
#: them is part of it), m.
WORKER_CHORD = 0.3
#: Control steps held by its own body (a turn or a lane) before a robot manoeuvres; then every
#: ``HOLD_RETRY`` steps while no manoeuvre is found.
HOLD_STEPS, HOLD_RETRY = 30, 20
#: A manoeuvre's turn (rad, steps of) and straight run (m, at most and steps of), and the cost of
#: a radian of turn against a metre of run.
MANOEUVRE_TURN_STEP, MANOEUVRE_RUN, MANOEUVRE_RUN_STEP = 0.15, 0.5, 0.05
MANOEUVRE_TURN_COST = 0.35


def _carrot(shape: RouteShape, index: int, look: float) -> NDArray[np.float64]:
    """The point of ``shape`` ``look`` metres (of arc) ahead of point ``index`` (or its end)."""
    ahead = index
    while ahead + 1 < len(shape.s) and shape.s[ahead] - shape.s[index] < look:
        ahead += 1
    return np.asarray(shape.points[ahead], dtype=np.float64)


def _outline(
    pose: tuple[float, float, float], half_length: float, half_width: float
) -> NDArray[np.float64]:
    """Points every 2 cm (at most) along the outline of a footprint at ``pose``, shape (n, 2)."""
    x, y, th = pose
    u = np.linspace(-half_length, half_length, int(2 * half_length / 0.02) + 2)
    v = np.linspace(-half_width, half_width, int(2 * half_width / 0.02) + 2)
    local = np.concatenate(
        [
            np.c_[u, np.full_like(u, half_width)],
            np.c_[u, np.full_like(u, -half_width)],
            np.c_[np.full_like(v, half_length), v],
            np.c_[np.full_like(v, -half_length), v],
        ]
    )
    c, s = math.cos(th), math.sin(th)
    return np.c_[x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]]
