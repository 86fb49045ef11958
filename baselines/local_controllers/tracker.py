"""Pure-pursuit path tracker, the local stage of the ACO and GA baselines (docs/algorithms.md §3.2).

The baselines have no local obstacle avoidance (so that "collisions" measures the global planner
plus a plain executor). The tracker steers towards a look-ahead point on the global path
(pure pursuit, Coulter 1992: κ = 2·sin α / L_d, ω = u·κ), drives at a speed limit reduced on
tight curvature, turns in place when the target is behind, and slows down so that it can stop at
the final goal. Its only use of the lidar is an emergency stop: when the predicted arc of the
command it wants to execute brings the footprint into contact with any lidar hit within
``ttc_stop`` = 1 s (time to collision < 1 s), it commands a stop and reports itself ``blocked``;
the navigation policy replans the global path after 3 s blocked.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.kinematics import DriveLimits
from acodwa_env.policy import EpisodeContext
from baselines.local_controllers.critics import Footprint, rectangle_point_distance
from baselines.local_controllers.objective import Decision
from baselines.local_controllers.rollouts import rollout
from baselines.local_controllers.scan import Scan


class PurePursuitTracker:
    """Pure pursuit with a speed limit and a time-to-collision stop.

    Args:
        v_max: speed limit, m/s (at most the robot's v_max).
        k_curvature: speed reduction u = v_max / (1 + k·|κ|).
        rotate_threshold: |α| above which the robot turns in place, rad.
        k_rotate: in-place turn gain, ω = k·α (clipped to ω_max).
        ttc_stop: stop when the predicted contact is closer than this, s.
        inflation: footprint inflation for the contact check, m.
        n_circles: circles covering the footprint.
        check_dt: sample step of the contact check, s.
    """

    def __init__(
        self,
        *,
        v_max: float = 1.5,
        k_curvature: float = 1.0,
        rotate_threshold: float = math.pi / 3,
        k_rotate: float = 2.0,
        ttc_stop: float = 1.0,
        inflation: float = 0.05,
        n_circles: int = 3,
        check_dt: float = 0.1,
    ) -> None:
        if not (v_max > 0 and ttc_stop > 0 and check_dt > 0 and k_curvature >= 0):
            raise ConfigError(
                f"need v_max, ttc_stop, check_dt > 0 and k_curvature >= 0; got {v_max}, "
                f"{ttc_stop}, {check_dt}, {k_curvature}"
            )
        self.v_lim, self.k_curvature = v_max, k_curvature
        self.rotate_threshold, self.k_rotate = rotate_threshold, k_rotate
        self.ttc_stop, self.check_dt = ttc_stop, check_dt
        self.inflation, self.n_circles = inflation, n_circles
        self.limits = DriveLimits()
        self.dt = 0.1
        self.goal_tolerance = 0.3
        self.footprint = Footprint(inflation=inflation, n_circles=n_circles)
        self.blocked = False
        self.last: Decision | None = None

    def reset(self, context: EpisodeContext) -> None:
        """Takes the robot model of a new episode."""
        self.limits = context.robot.limits
        self.dt = float(context.dt)
        self.goal_tolerance = float(context.goal_tolerance)
        self.footprint = Footprint(
            context.robot.length, context.robot.width, self.inflation, self.n_circles
        )
        self.blocked = False
        self.last = None

    def pursue(
        self, pose: Sequence[float], target: Sequence[float], goal: Sequence[float] | None
    ) -> tuple[float, float]:
        """The pure-pursuit command (u, ω) towards ``target``."""
        dx, dy = target[0] - pose[0], target[1] - pose[1]
        dist = math.hypot(dx, dy)
        alpha = math.remainder(math.atan2(dy, dx) - pose[2], 2 * math.pi)
        w_max = self.limits.w_max
        if dist < 1e-6:
            return 0.0, 0.0
        if abs(alpha) > self.rotate_threshold:
            return 0.0, max(-w_max, min(w_max, self.k_rotate * alpha))
        kappa = 2.0 * math.sin(alpha) / dist
        u = min(self.v_lim, self.limits.v_max) / (1.0 + self.k_curvature * abs(kappa))
        if goal is not None:
            d_goal = math.hypot(goal[0] - pose[0], goal[1] - pose[1])
            u = min(
                u, math.sqrt(2 * self.limits.a_brake * max(d_goal - 0.5 * self.goal_tolerance, 0))
            )
        w = u * kappa
        if abs(w) > w_max:  # keep the curvature, slow down
            u, w = u * w_max / abs(w), math.copysign(w_max, w)
        return u, w

    def time_to_collision(
        self, pose: Sequence[float], u: float, w: float, points: NDArray[np.float64]
    ) -> float:
        """First time the footprint on the arc (u, ω) touches a lidar point (inf if never)."""
        if points.size == 0:
            return math.inf
        t = np.arange(0.0, self.ttc_stop + 1e-9, self.check_dt)
        x, y, th = rollout(pose, np.array([u]), np.array([w]), t)
        fp = self.footprint
        d = rectangle_point_distance(x[0], y[0], th[0], points, fp.half_length, fp.half_width)
        touching = d < 0.0
        return float(t[np.argmax(touching)]) if touching.any() else math.inf

    def compute(
        self,
        pose: Sequence[float],
        velocity: Sequence[float],
        target: Sequence[float],
        scan: Scan,
        *,
        goal: Sequence[float] | None = None,
        path: NDArray[np.float64] | None = None,
        speed_cap: float | None = None,
    ) -> Decision:
        """One tracking decision (same signature as the DWA's ``compute``).

        Args:
            pose: robot pose (x, y, theta).
            velocity: measured (u, ω).
            target: look-ahead point on the global path, world.
            scan: the processed lidar scan (all hits are used for the stop).
            goal: final goal when the target is the goal (the robot slows to stop there).
            path: unused (the target already follows the path).
            speed_cap: speed limit for the goal and sharp turns ahead, m/s.

        Returns:
            The :class:`~baselines.local_controllers.dwa.Decision`; ``recovery == "stop"`` when
            the time to collision is below ``ttc_stop``.
        """
        u, w = self.pursue(pose, target, goal)
        if speed_cap is not None and u > speed_cap:  # keep the curvature
            w, u = w * speed_cap / u, speed_cap
        u_check = max(u, float(velocity[0]))
        ttc = self.time_to_collision(pose, u_check, w, scan.points)
        # Turning in place is never blocked: it is how the tracker leaves a contact.
        self.blocked = ttc < self.ttc_stop and u_check > 1e-3
        recovery = "stop" if self.blocked else None
        if self.blocked:
            u, w = 0.0, 0.0
        t = np.arange(1, 11) * self.dt
        x, y, _ = rollout(pose, np.array([u]), np.array([w]), t)
        traj = np.vstack([[pose[0], pose[1]], np.stack([x[0], y[0]], axis=1)])
        self.last = Decision(u, w, traj, 1, 0 if self.blocked else 1, {}, {}, recovery)
        return self.last
