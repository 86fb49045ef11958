"""The pymunk warehouse world: one space with shelves, walls, robots and moving obstacles.

A control step applies each robot's (v, w) target through the acceleration window, then runs
``substeps`` physics steps, pointing every control body along its robot's heading before each.
A new :class:`World` (and a new ``pymunk.Space``) is built at every reset, because a space keeps
order-dependent solver state.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import pymunk
import pymunk.batch
from numpy.typing import NDArray

from acodwa_env.config import EnvConfig
from acodwa_env.grid import Cell, DistanceField
from acodwa_env.layouts import Layout
from acodwa_env.sim.contacts import ContactTracker
from acodwa_env.sim.layout import shelf_boxes, wall_boxes
from acodwa_env.sim.lidar import footprint_clearance, raycast
from acodwa_env.sim.obstacles import MovingObstacle
from acodwa_env.sim.robot import SHELF, WALL, DiffDriveRobot

#: What :meth:`World._read_robots` asks pymunk for: per body angle, x, y, vx, vy, w (and its id).
_READ_FIELDS = (
    pymunk.batch.BodyFields.BODY_ID
    | pymunk.batch.BodyFields.ANGLE
    | pymunk.batch.BodyFields.POSITION
    | pymunk.batch.BodyFields.VELOCITY
    | pymunk.batch.BodyFields.ANGULAR_VELOCITY
)


def ray_angles(n_rays: int, fov: float) -> NDArray[np.float64]:
    """Lidar ray angles in the robot frame, centred on the heading.

    A full circle (fov = 2π) spaces ``n_rays`` rays evenly starting at -π; a partial fov spans
    [-fov/2, fov/2] with both ends included.
    """
    if fov >= 2 * np.pi - 1e-9:
        return -np.pi + 2 * np.pi * np.arange(n_rays) / n_rays
    if n_rays == 1:
        return np.zeros(1)
    return np.linspace(-fov / 2, fov / 2, n_rays)


@nb.njit(cache=True)
def _robot_state(rec, rows, chord, sinc):
    # poses (x, y, theta) and odometry (v, w) of the robots from pymunk.batch records
    # (angle, x, y, vx, vy, w); v is the body's speed along the commanded chord
    n = rows.shape[0]
    poses = np.empty((n, 3))
    vel = np.empty((n, 2))
    for i in range(n):
        k = rows[i] * 6
        poses[i, 0] = rec[k + 1]
        poses[i, 1] = rec[k + 2]
        poses[i, 2] = rec[k]
        vel[i, 0] = (rec[k + 3] * chord[i, 0] + rec[k + 4] * chord[i, 1]) / sinc[i]
        vel[i, 1] = rec[k + 5]
    return poses, vel


class World:
    """The simulated warehouse.

    Args:
        layout: the floor plan.
        config: the environment configuration.
        starts: (n_robots, 3) start poses.
        obstacle_cells: start cells of the moving obstacles (workers first, then carts).
        rng: stream for the obstacles' routes.
        field: the layout's signed distance field (built if not given; the env caches it).
    """

    def __init__(
        self,
        layout: Layout,
        config: EnvConfig,
        starts: NDArray[np.float64],
        obstacle_cells: list[Cell],
        rng: np.random.Generator,
        field: DistanceField | None = None,
    ) -> None:
        self.layout = layout
        self.config = config
        grid = layout.grid
        phys = config.physics
        self.dt = phys.dt
        self.sub_dt = phys.dt / phys.substeps
        self.substeps = phys.substeps
        self.time = 0.0
        space = pymunk.Space()
        space.iterations = 20
        space.collision_slop = phys.collision_slop
        space.damping = 1.0
        self.space = space
        static = space.static_body
        for boxes, ctype in ((shelf_boxes(grid), SHELF), (wall_boxes(grid), WALL)):
            for x0, y0, x1, y1 in boxes:
                poly = pymunk.Poly(static, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)], radius=0.0)
                poly.collision_type = ctype
                poly.friction = 0.5
                space.add(poly)
        self.robots = [
            DiffDriveRobot(space, i, (float(p[0]), float(p[1]), float(p[2])), config.robot)
            for i, p in enumerate(starts)
        ]
        self.n_robots = len(self.robots)
        self.contacts = ContactTracker(self.n_robots, phys.debounce)
        self.contacts.robot_of_shape = {r.shape: r.index for r in self.robots}
        self.contacts.install(space)
        ob = config.obstacles
        self.obstacles: list[MovingObstacle] = []
        for k, cell in enumerate(obstacle_cells):
            sub = np.random.default_rng(rng.integers(2**63))
            if k < ob.n_workers:
                kind, size, speed = "worker", (ob.worker_radius, ob.worker_radius), ob.worker_speed
            else:
                kind, size, speed = "cart", (ob.cart_length / 2, ob.cart_width / 2), ob.cart_speed
            self.obstacles.append(
                MovingObstacle(
                    space, grid, cell, kind, size, speed, ob.route, sub, phys.dt, ob.patience
                )
            )
        self.angles = ray_angles(config.lidar.n_rays, config.lidar.fov)
        self.field = field if field is not None else grid.signed_distance_field(0.05)
        self._occ = np.ascontiguousarray(grid.occupied)
        self.robot_radius = config.robot.radius
        self._state: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self._buffer = pymunk.batch.Buffer()
        self._ids = b""
        self._rows = np.zeros(0, dtype=np.int64)
        self._chord = np.array([r.chord for r in self.robots], dtype=np.float64).reshape(-1, 2)
        self._sinc = np.ones(self.n_robots)
        spec = config.robot
        self._robot_rows = np.zeros((self.n_robots, 7))
        self._robot_rows[:, 3] = spec.length / 2
        self._robot_rows[:, 4] = spec.width / 2
        self._robot_rows[:, 6] = np.arange(self.n_robots)
        self._all_in_space = True

    # ------------------------------------------------------------------ state
    def _read_robots(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Poses (n, 3) and odometry (n, 2), read from pymunk in one batched call.

        ``pymunk.batch`` copies every body's angle, position and velocities into one buffer
        (the exact floats the per-body properties return); the robots' rows are found by body
        id once and re-found only when the space's body list changes.
        """
        buf = self._buffer
        buf.clear()
        pymunk.batch.get_space_bodies(self.space, _READ_FIELDS, buf)
        ids = bytes(buf.int_buf())
        if ids != self._ids:
            row = {b: k for k, b in enumerate(np.frombuffer(ids, dtype=np.int64).tolist())}
            self._rows = np.array([row.get(r.body.id, -1) for r in self.robots], dtype=np.int64)
            self._ids = ids
        rec = np.frombuffer(buf.float_buf(), dtype=np.float64)
        poses, vel = _robot_state(rec, self._rows, self._chord, self._sinc)
        if not self._all_in_space:  # robots taken out of the space: read one by one
            for i in np.flatnonzero(self._rows < 0):
                r = self.robots[i]
                poses[i] = (r.body.position.x, r.body.position.y, r.body.angle)
                vel[i] = r.odometry()
        return poses, vel

    def poses(self) -> NDArray[np.float64]:
        """(n, 3) poses (x, y, theta) of all robots (theta unwrapped), read now."""
        return self._read_robots()[0]

    def velocities(self, poses: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """(n, 2) measured (v, w) of the robots (see :meth:`DiffDriveRobot.odometry`), read now."""
        return self._read_robots()[1]

    def bodies(self, poses: NDArray[np.float64]) -> NDArray[np.float64]:
        """Rows (x, y, theta, half_length, half_width, kind, owner) of robots and obstacles."""
        n = self.n_robots
        if self._all_in_space:
            robots = self._robot_rows
            robots[:, :3] = poses
        else:
            keep = [r.in_space for r in self.robots]
            robots = self._robot_rows[keep]
            robots[:, :3] = poses[keep]
        if not self.obstacles:
            return robots.copy() if n else np.zeros((0, 7))
        return np.concatenate([robots, np.array([o.row() for o in self.obstacles])])

    def scan(
        self, poses: NDArray[np.float64], bodies: NDArray[np.float64], active: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        """Noise-free lidar ranges (n, n_rays) for the active robots."""
        g = self.layout.grid
        return raycast(
            poses, active, self.angles, float(self.config.lidar.range), self._occ,
            float(g.resolution), g.origin[0], g.origin[1], bodies,
        )  # fmt: skip

    def clearance(
        self, poses: NDArray[np.float64], bodies: NDArray[np.float64], active: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        """Footprint clearance (n,) of the active robots to everything else, metres."""
        spec = self.config.robot
        f = self.field
        return footprint_clearance(
            poses, active, spec.length / 2, spec.width / 2, f.values, f.resolution,
            f.origin[0], f.origin[1], bodies,
        )  # fmt: skip

    # ------------------------------------------------------------------ control
    def step(self, targets: NDArray[np.float64], moving: NDArray[np.bool_]) -> None:
        """Advances one control period.

        Args:
            targets: (n, 2) requested (v, w) per robot; rows of non-moving robots are ignored.
            moving: (n,) robots that drive; the others brake to a stop (parked).
        """
        _, vel = self.state()
        self.advance(self.commands(vel, targets, moving))

    def commands(
        self, vel: NDArray[np.float64], targets: NDArray[np.float64], moving: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        """The (v, w) commands (n, 2) the drives execute: targets through the acceleration window.

        Elementwise per robot, so the vector env clamps all copies' robots in one call.
        """
        cmd = self.config.robot.limits.clamp_commands(vel, targets, self.dt)
        cmd[~moving] = 0.0
        return cmd

    def advance(self, cmd: NDArray[np.float64]) -> None:
        """Drives every robot with its command (n, 2) for one control period of physics."""
        poses, _ = self.state()
        if self.obstacles:
            xy = poses[:, :2][[r.in_space for r in self.robots]]
            for o in self.obstacles:
                o.update(xy, self.robot_radius)
        self.contacts.clear_step()
        dt = self.dt
        for r, (v, w), angle in zip(self.robots, cmd.tolist(), poses[:, 2].tolist(), strict=True):
            r.v_cmd = v
            r.w_cmd = w
            if r.in_space:
                r.drive(dt, angle)
        self._chord = np.array([r.chord for r in self.robots])
        self._sinc = np.array([r.sinc for r in self.robots])
        for _ in range(self.substeps):
            self.space.step(self.sub_dt)
            self.time += self.sub_dt
            self.contacts.time = self.time
        self._state = None

    def state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Poses (n, 3) and odometry (n, 2) after the last step, read once and cached."""
        if self._state is None:
            self._state = self._read_robots()
        return self._state

    def remove_robot(self, index: int) -> None:
        """Takes a robot out of the world (``finished_robots="remove"``)."""
        self.robots[index].remove(self.space)
        self._all_in_space = False
        self._state = None
