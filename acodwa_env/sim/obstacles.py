"""Moving obstacles that are not agents: workers (circles) and carts (boxes).

They are kinematic pymunk bodies following scripted routes along the aisles: either A* routes to
random free cells (``random_waypoints``) or back and forth between two cells (``patrol``).
A worker waits while a robot stands within its stopping distance ahead, as a person would, so it
never shoves a robot into a shelf; after ``patience`` seconds of waiting it walks another way (a
new route whose first leg no robot blocks), as a person would rather than stand before a robot
that cannot reverse for ever (docs/environment.md, "Workers and carts").
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
from numpy.typing import NDArray

from acodwa_env.errors import PlanningError
from acodwa_env.grid import Cell, OccupancyGrid
from acodwa_env.sim.robot import OBSTACLE

#: Highest turning rate of a cart, rad/s (its heading follows its route smoothly).
CART_TURN_RATE = 1.5

#: Random goals drawn for a new route when the patience runs out (the first unblocked is taken).
REROUTE_TRIES = 8


class MovingObstacle:
    """A worker or a cart on a scripted route.

    Args:
        space: the pymunk space.
        grid: floor plan for routing.
        start: start cell.
        kind: ``"worker"`` (circle) or ``"cart"`` (box).
        size: (half_length, half_width); a worker's radius is half_length.
        speed: walking speed, m/s.
        route: ``"random_waypoints"`` or ``"patrol"``.
        rng: the obstacle's random stream (route choice).
        dt: the control period at which :meth:`update` is called, s.
        patience: seconds of waiting for a robot before it walks another way (None: it waits
            for as long as the robot stands there).
    """

    def __init__(
        self,
        space: pymunk.Space,
        grid: OccupancyGrid,
        start: Cell,
        kind: str,
        size: tuple[float, float],
        speed: float,
        route: str,
        rng: np.random.Generator,
        dt: float = 0.1,
        patience: float | None = None,
    ) -> None:
        self.grid = grid
        self.dt, self.patience = dt, patience
        self.waited = 0.0  # seconds of the current wait for a robot
        self.kind = kind
        self.half_length, self.half_width = size
        self.speed = speed
        self.route = route
        self.rng = rng
        self.body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.body.position = grid.cell_to_world(start)
        if kind == "worker":
            self.shape: pymunk.Shape = pymunk.Circle(self.body, self.half_length)
        else:
            self.shape = pymunk.Poly.create_box(
                self.body, (2 * self.half_length, 2 * self.half_width)
            )
        self.shape.collision_type = OBSTACLE
        space.add(self.body, self.shape)
        self.free = grid.free_cells()
        self.home = start
        self.patrol_end = self._random_cell()
        self.waypoints: list[tuple[float, float]] = []
        self._plan_from(start, self.patrol_end)

    def _random_cell(self) -> Cell:
        c = self.free[self.rng.integers(len(self.free))]
        return int(c[0]), int(c[1])

    def _plan_from(self, start: Cell, goal: Cell) -> None:
        try:
            cells, _ = self.grid.astar(start, goal)
        except PlanningError:
            cells = [start]
        self.waypoints = [self.grid.cell_to_world(c) for c in cells[1:]]

    def _next_route(self) -> None:
        here = self.grid.world_to_cell(*self.body.position)
        if self.route == "patrol":
            goal = self.home if here == self.patrol_end else self.patrol_end
        else:
            goal = self._random_cell()
        self._plan_from(here, goal)

    def update(self, robot_xy: NDArray[np.float64], robot_radius: float) -> None:
        """Sets the velocity for the next control step (stops if a robot is just ahead).

        Args:
            robot_xy: (n, 2) positions of the robots in the world.
            robot_radius: the robots' bounding radius, m.
        """
        if not self.waypoints:
            self._next_route()
        if not self.waypoints:
            self.body.velocity = (0.0, 0.0)
            self.body.angular_velocity = 0.0
            return
        px, py = self.body.position
        tx, ty = self.waypoints[0]
        dx, dy = tx - px, ty - py
        dist = math.hypot(dx, dy)
        if dist < 0.05:
            self.waypoints.pop(0)
            self.update(robot_xy, robot_radius)
            return
        ux, uy = dx / dist, dy / dist
        if self.kind == "cart":
            # a cart turns at a bounded rate, on the spot, before it rolls on
            err = math.remainder(math.atan2(uy, ux) - self.body.angle, 2 * math.pi)
            self.body.angular_velocity = max(-CART_TURN_RATE, min(CART_TURN_RATE, err / 0.1))
            if abs(err) > 0.3:
                self.body.velocity = (0.0, 0.0)
                return
        if self._blocked(robot_xy, robot_radius, ux, uy):
            self.waited += self.dt
            if (
                self.patience is not None
                and self.waited >= self.patience
                and self._reroute(robot_xy, robot_radius)
            ):
                self.waited = 0.0
                self.update(robot_xy, robot_radius)
                return
            self.body.velocity = (0.0, 0.0)
            self.body.angular_velocity = 0.0
            return
        self.waited = 0.0
        v = min(self.speed, dist / 0.1)
        self.body.velocity = (ux * v, uy * v)

    def _blocked(
        self, robot_xy: NDArray[np.float64], robot_radius: float, ux: float, uy: float
    ) -> bool:
        """Whether a robot stands within the stopping distance ahead along (ux, uy)."""
        if not len(robot_xy):
            return False
        px, py = self.body.position
        rel = robot_xy - np.array([px, py])
        ahead = rel @ np.array([ux, uy])
        lateral = np.abs(rel @ np.array([-uy, ux]))
        stop = self.half_length + robot_radius + 0.4
        blocked = (ahead > 0) & (ahead < stop) & (lateral < self.half_width + robot_radius)
        return bool(blocked.any())

    def _reroute(self, robot_xy: NDArray[np.float64], robot_radius: float) -> bool:
        """A new route whose first leg no robot blocks (``REROUTE_TRIES`` random goals).

        Returns whether one was found; otherwise the current route stays and the worker waits.
        """
        here = self.grid.world_to_cell(*self.body.position)
        px, py = self.body.position
        for _ in range(REROUTE_TRIES):
            goal = self._random_cell()
            try:
                cells, _ = self.grid.astar(here, goal)
            except PlanningError:
                continue
            points = [self.grid.cell_to_world(c) for c in cells[1:]]
            # the first waypoint that is not where the worker stands sets the direction
            lead = next((q for q in points if math.hypot(q[0] - px, q[1] - py) >= 0.05), None)
            if lead is None:
                continue
            d = math.hypot(lead[0] - px, lead[1] - py)
            if not self._blocked(robot_xy, robot_radius, (lead[0] - px) / d, (lead[1] - py) / d):
                self.waypoints = points  # a patrol resumes towards its end from that goal
                return True
        return False

    def row(self) -> tuple[float, float, float, float, float, float, float]:
        """The body as a lidar/clearance row (x, y, theta, half_length, half_width, kind, owner)."""
        x, y = self.body.position
        circle = 1.0 if self.kind == "worker" else 0.0
        return (x, y, self.body.angle, self.half_length, self.half_width, circle, -1.0)
