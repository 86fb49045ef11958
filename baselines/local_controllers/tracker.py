"""Pure-pursuit path tracker, the local stage of the ACO and GA baselines (docs/algorithms.md §3.2).

The baselines have no local obstacle avoidance (so that "collisions" measures the global planner
plus a plain executor). The tracker steers towards a look-ahead point on the global path
(pure pursuit, Coulter 1992: κ = 2·sin α / L_d, ω = u·κ), drives at a speed limit reduced on
tight curvature, turns in place when the target is more than ``rotate_threshold`` = 30° off the
heading and keeps turning until it is within ``rotate_exit`` = 15° (a hysteresis), and slows down
so that it can stop at the final goal. In a 1 m aisle the robot has 0.25 m on each side: one that
drives off at up to 60° to its lane, or swings into the next aisle on a pure-pursuit arc 50° off
it, puts its nose into a shelf before the arc has turned it (docs/planners_local.md, "Trackers
at the corners of 1 m aisles").

Its only use of the lidar is an emergency stop: when the predicted arc of the command it wants
to execute brings the footprint into contact with any lidar hit within ``ttc_stop`` = 1 s (time
to collision < 1 s), it commands a stop and reports itself ``blocked``; the navigation policy
replans the global path after 3 s blocked.

The stop rule agrees with the goal tolerance: the predicted arc ends where the robot stops for
its goal (the first sample within half the tolerance of it, where the goal's speed cap reaches
0), so a shelf or wall beyond a goal that sits against it does not stop the final approach.
After ``recovery_after`` seconds blocked the tracker **backs off**: it turns in place away from
the point that blocks it (the first lidar hit its footprint would touch) and drives up to
``backoff_distance`` away from it (forward: the robot has v_min = 0; backwards when
v_min < 0), each phase with the same stop check and at most ``recovery_timeout`` seconds; then it
re-approaches along the path, which the navigation policy has replanned meanwhile.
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
        rotate_exit: |α| at which a turn in place ends, rad (at most ``rotate_threshold``, which
            is no hysteresis).
        k_rotate: in-place turn gain, ω = k·α (clipped to ω_max).
        ttc_stop: stop when the predicted contact is closer than this, s.
        inflation: footprint inflation for the contact check, m.
        n_circles: circles covering the footprint.
        check_dt: sample step of the contact check, s.
        recovery_after: blocked time after which the tracker backs off, s (None: never).
        backoff_distance: distance driven away from the blocking point, m.
        backoff_speed: speed of the back-off drive, m/s.
        recovery_timeout: longest duration of each back-off phase (turn, drive), s.
    """

    #: The navigation policy hands the final goal at every step (the stop rule needs it).
    wants_goal = True

    def __init__(
        self,
        *,
        v_max: float = 1.5,
        k_curvature: float = 1.0,
        rotate_threshold: float = math.pi / 6,
        rotate_exit: float = math.pi / 12,
        k_rotate: float = 2.0,
        ttc_stop: float = 1.0,
        inflation: float = 0.05,
        n_circles: int = 3,
        check_dt: float = 0.1,
        recovery_after: float | None = 2.0,
        backoff_distance: float = 0.5,
        backoff_speed: float = 0.3,
        recovery_timeout: float = 3.0,
    ) -> None:
        if not (v_max > 0 and ttc_stop > 0 and check_dt > 0 and k_curvature >= 0):
            raise ConfigError(
                f"need v_max, ttc_stop, check_dt > 0 and k_curvature >= 0; got {v_max}, "
                f"{ttc_stop}, {check_dt}, {k_curvature}"
            )
        if not 0 < rotate_exit <= rotate_threshold:
            raise ConfigError(
                f"rotate_exit must be in (0, rotate_threshold = {rotate_threshold}] rad, got "
                f"{rotate_exit!r}"
            )
        if recovery_after is not None and not recovery_after > 0:
            raise ConfigError(f"recovery_after must be > 0 s or None, got {recovery_after!r}")
        if not (backoff_distance > 0 and backoff_speed > 0 and recovery_timeout > 0):
            raise ConfigError(
                "need backoff_distance, backoff_speed, recovery_timeout > 0; got "
                f"{backoff_distance}, {backoff_speed}, {recovery_timeout}"
            )
        self.recovery_after, self.backoff_distance = recovery_after, backoff_distance
        self.backoff_speed, self.recovery_timeout = backoff_speed, recovery_timeout
        self.v_lim, self.k_curvature = v_max, k_curvature
        self.rotate_threshold, self.k_rotate = rotate_threshold, k_rotate
        self.rotate_exit = rotate_exit
        self.turning = False  # in a turn in place (until |α| <= rotate_exit)
        self.ttc_stop, self.check_dt = ttc_stop, check_dt
        self.inflation, self.n_circles = inflation, n_circles
        self.limits = DriveLimits()
        self.dt = 0.1
        self.goal_tolerance = 0.3
        self.footprint = Footprint(inflation=inflation, n_circles=n_circles)
        self.blocked = False
        self.last: Decision | None = None
        self._reset_recovery()

    def _reset_recovery(self) -> None:
        self.blocked_time = 0.0
        self.phase: str | None = None  # None (tracking), "turn" or "drive"
        self._phase_time = 0.0
        self._away = 0.0  # heading away from the blocking point
        self._phase_start = np.zeros(2)
        self._blocker: NDArray[np.float64] | None = None

    def reset(self, context: EpisodeContext, *, rng: np.random.Generator | None = None) -> None:
        """Takes the robot model of a new episode (the tracker draws nothing: ``rng`` is unused)."""
        self.limits = context.robot.limits
        self.dt = float(context.dt)
        self.goal_tolerance = float(context.goal_tolerance)
        self.footprint = Footprint(
            context.robot.length, context.robot.width, self.inflation, self.n_circles
        )
        self.blocked = False
        self.turning = False
        self.last = None
        self._reset_recovery()

    def pursue(
        self, pose: Sequence[float], target: Sequence[float], goal: Sequence[float] | None
    ) -> tuple[float, float]:
        """The pure-pursuit command (u, ω) towards ``target`` (updates the turn-in-place state)."""
        dx, dy = target[0] - pose[0], target[1] - pose[1]
        dist = math.hypot(dx, dy)
        alpha = math.remainder(math.atan2(dy, dx) - pose[2], 2 * math.pi)
        w_max = self.limits.w_max
        if dist < 1e-6:
            return 0.0, 0.0
        limit = self.rotate_exit if self.turning else self.rotate_threshold
        self.turning = abs(alpha) > limit
        if self.turning:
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

    def first_contact(
        self,
        pose: Sequence[float],
        u: float,
        w: float,
        points: NDArray[np.float64],
        goal: Sequence[float] | None = None,
    ) -> tuple[float, NDArray[np.float64] | None]:
        """First time the footprint on the arc (u, ω) touches a lidar point, and that point.

        With ``goal`` the arc ends at its first sample within half the goal tolerance of the
        goal: the robot stops there (the goal's speed cap is 0), so points it would only reach
        beyond the goal do not count.

        Returns:
            (time, point), or (inf, None) if no point is touched within ``ttc_stop``.
        """
        if points.size == 0:
            return math.inf, None
        t = np.arange(0.0, self.ttc_stop + 1e-9, self.check_dt)
        x, y, th = rollout(pose, np.array([u]), np.array([w]), t)
        x, y, th = x[0], y[0], th[0]
        if goal is not None:
            near = np.hypot(x - goal[0], y - goal[1]) <= 0.5 * self.goal_tolerance
            if near.any():
                stop = int(np.argmax(near)) + 1
                t, x, y, th = t[:stop], x[:stop], y[:stop], th[:stop]
        fp = self.footprint
        touching = rectangle_point_distance(x, y, th, points, fp.half_length, fp.half_width) < 0
        if not touching.any():
            return math.inf, None
        k = int(np.argmax(touching))
        nearest = int(np.argmin(np.hypot(points[:, 0] - x[k], points[:, 1] - y[k])))
        return float(t[k]), np.asarray(points[nearest], dtype=np.float64)

    def time_to_collision(
        self,
        pose: Sequence[float],
        u: float,
        w: float,
        points: NDArray[np.float64],
        goal: Sequence[float] | None = None,
    ) -> float:
        """First time the footprint on the arc (u, ω) touches a lidar point (inf if never)."""
        return self.first_contact(pose, u, w, points, goal)[0]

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
            goal: the final goal: the robot slows to stop there, and the stop check ends there.
            path: unused (the target already follows the path).
            speed_cap: speed limit for the goal and sharp turns ahead, m/s.

        Returns:
            The :class:`~baselines.local_controllers.dwa.Decision`; ``recovery`` is ``"stop"``
            when the time to collision is below ``ttc_stop``, ``"backoff"`` while backing off.
        """
        recovery: str | None
        if self.phase is not None:
            u, w, recovery = self._back_off(pose, scan)
        else:
            u, w = self.pursue(pose, target, goal)
            if speed_cap is not None and u > speed_cap:  # keep the curvature
                w, u = w * speed_cap / u, speed_cap
            u_check = max(u, float(velocity[0]))
            ttc, blocker = self.first_contact(pose, u_check, w, scan.points, goal)
            # Turning in place is never blocked: it is how the tracker leaves a contact.
            self.blocked = ttc < self.ttc_stop and u_check > 1e-3
            recovery = "stop" if self.blocked else None
            if self.blocked:
                u, w = 0.0, 0.0
                self._blocker = blocker
            self.blocked_time = self.blocked_time + self.dt if self.blocked else 0.0
            if self.recovery_after is not None and self.blocked_time >= self.recovery_after:
                self._start_phase("turn", pose)
        t = np.arange(1, 11, dtype=np.float64) * self.dt
        x, y, _ = rollout(pose, np.array([u]), np.array([w]), t)
        traj = np.vstack([[pose[0], pose[1]], np.stack([x[0], y[0]], axis=1)])
        self.last = Decision(u, w, traj, 1, 0 if self.blocked else 1, {}, {}, recovery)
        return self.last

    def _start_phase(self, phase: str | None, pose: Sequence[float]) -> None:
        self.phase, self._phase_time = phase, 0.0
        self._phase_start = np.array(pose[:2], dtype=np.float64)
        if phase is None:
            self.blocked_time = 0.0
        elif phase == "turn" and self._blocker is not None:
            away = np.asarray(pose[:2]) - self._blocker
            self._away = math.atan2(away[1], away[0])
            if self.limits.v_min < 0:  # reversing leaves it: face the blocker, drive backwards
                self._away = math.remainder(self._away + math.pi, 2 * math.pi)

    def _back_off(self, pose: Sequence[float], scan: Scan) -> tuple[float, float, str]:
        """One step of the back-off: turn away from the blocking point, then drive away."""
        self._phase_time += self.dt
        if self._phase_time > self.recovery_timeout:
            self._start_phase("drive" if self.phase == "turn" else None, pose)
            return 0.0, 0.0, "backoff"
        if self.phase == "turn":
            err = math.remainder(self._away - pose[2], 2 * math.pi)
            if abs(err) < 0.2:
                self._start_phase("drive", pose)
                return 0.0, 0.0, "backoff"
            w_max = self.limits.w_max
            return 0.0, max(-w_max, min(w_max, self.k_rotate * err)), "backoff"
        u = self.backoff_speed if self.limits.v_min >= 0 else -self.backoff_speed
        u = max(u, self.limits.v_min)
        driven = float(np.hypot(*(np.asarray(pose[:2]) - self._phase_start)))
        if u == 0.0 or driven >= self.backoff_distance:
            self._start_phase(None, pose)
            return 0.0, 0.0, "backoff"
        if self.time_to_collision(pose, u, 0.0, scan.points) < self.ttc_stop:
            self._start_phase(None, pose)  # no room to back off: re-approach (and replan)
            return 0.0, 0.0, "backoff"
        return u, 0.0, "backoff"
