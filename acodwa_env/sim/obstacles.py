"""Moving obstacles that are not agents: workers (circles) and carts (boxes).

They are kinematic pymunk bodies following scripted routes along the aisles: either A* routes to
random free cells (``random_waypoints``) or back and forth between two cells (``patrol``).
A worker waits while a robot stands within its stopping distance ahead, as a person would, so it
never shoves a robot into a shelf.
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
    ) -> None:
        self.grid = grid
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
        if len(robot_xy):
            rel = robot_xy - np.array([px, py])
            ahead = rel @ np.array([ux, uy])
            lateral = np.abs(rel @ np.array([-uy, ux]))
            stop = self.half_length + robot_radius + 0.4
            blocked = (ahead > 0) & (ahead < stop) & (lateral < self.half_width + robot_radius)
            if blocked.any():
                self.body.velocity = (0.0, 0.0)
                self.body.angular_velocity = 0.0
                return
        v = min(self.speed, dist / 0.1)
        self.body.velocity = (ux * v, uy * v)

    def row(self) -> tuple[float, float, float, float, float, float, float]:
        """The body as a lidar/clearance row (x, y, theta, half_length, half_width, kind, owner)."""
        x, y = self.body.position
        circle = 1.0 if self.kind == "worker" else 0.0
        return (x, y, self.body.angle, self.half_length, self.half_width, circle, -1.0)
