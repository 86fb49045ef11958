"""A differential-drive robot as a dynamic pymunk body pulled by a kinematic control body.

This is pymunk's "tank" pattern: a pivot joint and a gear joint with bounded force and torque
tie the robot to a kinematic control body whose velocity is the commanded (v, w). The bounded
joints act as wheel traction, so the robot stops at shelves and can be pushed, and its motion in
free space is the unicycle arc of :func:`acodwa_env.kinematics.unicycle_step`.
"""

from __future__ import annotations

import math

import pymunk

from acodwa_env.config import RobotConfig

ROBOT = 1
SHELF = 2
WALL = 3
OBSTACLE = 4


# pymunk's property setters, called directly: ``Body.__setattr__`` checks every attribute name
# first, which doubled the cost of the two assignments each robot makes per control step.
_set_velocity = pymunk.Body.velocity.fset  # type: ignore[attr-defined]
_set_angular_velocity = pymunk.Body.angular_velocity.fset  # type: ignore[attr-defined]


class DiffDriveRobot:
    """One robot: body, box shape, control body and the drive joints.

    Args:
        space: the pymunk space to add the robot to.
        index: robot index (agent ``robot_<index>``).
        pose: start pose (x, y, theta).
        spec: footprint, mass and drive limits.
    """

    def __init__(
        self, space: pymunk.Space, index: int, pose: tuple[float, float, float], spec: RobotConfig
    ) -> None:
        self.index = index
        self.spec = spec
        moment = pymunk.moment_for_box(spec.mass, (spec.length, spec.width))
        self.body = pymunk.Body(spec.mass, moment)
        self.body.position = (pose[0], pose[1])
        self.body.angle = pose[2]
        self.shape = pymunk.Poly.create_box(self.body, (spec.length, spec.width))
        self.shape.collision_type = ROBOT
        self.shape.friction = 0.5
        self.shape.elasticity = 0.0
        self.control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.control.position = self.body.position
        self.control.angle = pose[2]
        self.pivot = pymunk.PivotJoint(self.control, self.body, (0, 0), (0, 0))
        self.pivot.max_bias = 0.0  # velocity-level coupling only: traction, not teleporting
        self.pivot.max_force = spec.max_force
        self.gear = pymunk.GearJoint(self.control, self.body, 0.0, 1.0)
        self.gear.error_bias = 0.0
        self.gear.max_bias = 0.0
        self.gear.max_force = spec.max_torque
        self.v_cmd = 0.0
        self.w_cmd = 0.0
        self.in_space = True
        self.chord = (math.cos(pose[2]), math.sin(pose[2]))
        self.sinc = 1.0
        space.add(self.body, self.shape, self.control, self.pivot, self.gear)

    def drive(self, dt: float, angle: float | None = None) -> None:
        """Sets the control body for the next control period of ``dt`` seconds.

        The control body moves along the chord of the commanded arc, at the speed that ends on
        the arc's end point: heading ``θ + wΔt/2`` and speed ``v·sinc(wΔt/2)``. The robot thus
        ends every control step where :func:`acodwa_env.kinematics.unicycle_step` predicts (in
        free space), while Python touches each body once per control step instead of once per
        substep (the dominant cost otherwise, see ``docs/performance.md``). ``angle`` is the
        body's current angle when the caller has already read it.
        """
        half = 0.5 * self.w_cmd * dt
        speed = self.v_cmd * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)
        heading = (self.body.angle if angle is None else angle) + half
        self.chord = (math.cos(heading), math.sin(heading))
        self.sinc = speed / self.v_cmd if self.v_cmd != 0.0 else 1.0
        _set_velocity(self.control, (speed * self.chord[0], speed * self.chord[1]))
        _set_angular_velocity(self.control, self.w_cmd)

    def odometry(self) -> tuple[float, float]:
        """Measured (v, w): the body's speed along the commanded chord, as wheel encoders see it.

        In free space this equals the executed command exactly; against a shelf it drops to 0.
        """
        vx, vy = self.body.velocity
        v = (vx * self.chord[0] + vy * self.chord[1]) / self.sinc
        return v, self.body.angular_velocity

    def remove(self, space: pymunk.Space) -> None:
        """Takes the robot out of the world."""
        if self.in_space:
            space.remove(self.body, self.shape, self.control, self.pivot, self.gear)
            self.in_space = False
