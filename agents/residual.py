"""``aco_ppo``'s residual base: the pure-pursuit command along the robot's own ACO path.

With ``path.residual: true`` the learner does not drive from scratch: each step a
:class:`TrackerBase` computes the command of the ``aco`` baseline's executor (the pure-pursuit
tracker of ``configs/planners/aco.yaml``, with its 1 s time-to-collision stop and its back-off,
``docs/algorithms.md`` §3.2) towards the look-ahead point of the
:class:`~agents.path_following.PathFollower`'s path, and the actor's action is added to it in
the env's normalised action space (``clip(base + a, -1, 1)``: the actor can still command any
(v, ω)). The base command is part of the observation. This is residual reinforcement learning
(the policy learns a correction of a fixed controller, Johannink et al. 2019; Silver et al. 2018)
and it is the reading of the paper's split that ``docs/rl.md`` ("aco_ppo") takes: the plan and
its executor set the route, the learned layer "adjusts the direction of motion and speed of the
robot timely according to the local obstacle distribution". With the actor's output at zero the
robot drives as the ``aco`` tracker would on ``aco_dwa``'s plan; the ``aco`` rows of the suites
are that ablation.

The base uses what the robot has: its pose, velocity, lidar, the floor plan and its own plan.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.kinematics import encode_action
from acodwa_env.policy import EpisodeContext
from agents.path_following import PathFollower
from baselines.local_controllers.dwa import DynamicWindowController
from baselines.local_controllers.scan import Scan, process_scan
from baselines.local_controllers.shield import CommandShield
from baselines.local_controllers.tracker import PurePursuitTracker
from baselines.navigation_policy import speed_cap
from baselines.registry import PlannerConfig, load_planner_config

#: Features the residual base adds to the observation: its normalised (v, ω).
N_BASE_FEATURES = 2


class TrackerBase:
    """The tracker command along a :class:`PathFollower`'s path (module docstring).

    Args:
        planner: planner config whose ``local_controller`` (a ``tracker``) and
            ``navigation`` (look-ahead, corner speed) give the base (``aco``).

    Raises:
        ConfigError: a planner config whose local controller is not the tracker.
    """

    def __init__(self, planner: str = "aco") -> None:
        cfg, params = _planner_with(planner, "tracker", "residual base", "aco")
        # the turn-in-place rule the checkpoints were trained with: beyond 60°, no hysteresis
        params.setdefault("rotate_threshold", math.pi / 3)
        params.setdefault("rotate_exit", params["rotate_threshold"])
        self.tracker = PurePursuitTracker(**params)
        nav = cfg.navigation
        self.lookahead, self.local_path_length = nav.lookahead, nav.local_path_length
        self.corner_speed, self.corner_margin = nav.corner_speed, nav.corner_margin
        self.context: EpisodeContext | None = None
        self.last = np.zeros(N_BASE_FEATURES, dtype=np.float32)
        self.scan: Scan | None = None

    def reset(self, context: EpisodeContext) -> None:
        """Takes the robot model of a new episode."""
        self.context = context
        self.tracker.reset(context)
        self.last = np.zeros(N_BASE_FEATURES, dtype=np.float32)
        self.scan = None

    def command(
        self, observation: Mapping[str, NDArray[np.float32]], follower: PathFollower
    ) -> NDArray[np.float32]:
        """The tracker's normalised (v, ω) on the follower's path (after its ``update``)."""
        ctx = self.context
        if ctx is None:
            raise RuntimeError("aco_ppo residual base: call reset(context) first")
        pose = np.asarray(observation["pose"], dtype=np.float64)
        vel = np.asarray(observation["velocity"], dtype=np.float64)
        scan = process_scan(
            observation["lidar"], ctx.ray_angles, pose, ctx.lidar.range, follower.field
        )
        self.scan = scan
        target, final = follower.point_ahead(self.lookahead)
        ahead = follower.path_ahead(self.local_path_length)
        lim = ctx.robot.limits
        # corners read one vertex at a time (corner_span 0), as when the checkpoints were trained
        cap = speed_cap(
            pose[:2], follower.goal, ahead, lim, ctx.goal_tolerance, self.corner_speed,
            self.corner_margin,
        )  # fmt: skip
        del final  # the tracker's stop check always gets the goal, as in the aco stack
        # slow down while the target is off-axis (the aco stack's ``regulated`` rule)
        alpha = math.atan2(target[1] - pose[1], target[0] - pose[0]) - pose[2]
        cap = min(cap, max(lim.v_max * math.cos(alpha), 0.0))
        d = self.tracker.compute(
            pose.tolist(), vel.tolist(), target.tolist(), scan, goal=follower.goal.tolist(),
            speed_cap=cap,
        )  # fmt: skip
        self.last = encode_action(d.v, d.w, lim)
        return self.last


def combine(base: NDArray[np.floating], action: NDArray[np.floating]) -> NDArray[np.float32]:
    """The executed normalised action: ``clip(base + action, -1, 1)`` (module docstring)."""
    out = np.asarray(base, dtype=np.float32) + np.asarray(action, dtype=np.float32)
    return np.clip(out, -1.0, 1.0).astype(np.float32)


def make_shield(planner: str = "aco_dwa") -> CommandShield:
    """A :class:`CommandShield` with the DWA of a planner config (its eq 15 and TTC settings).

    Raises:
        ConfigError: a planner config whose local controller is not the DWA.
    """
    _, params = _planner_with(planner, "dwa", "shield", "aco_dwa")
    return CommandShield(DynamicWindowController(**params))


def _planner_with(
    planner: str, controller: str, role: str, example: str
) -> tuple[PlannerConfig, dict[str, Any]]:
    """The planner config ``planner`` and the parameters of its ``controller`` local controller.

    Raises:
        ConfigError: it has another local controller (or none); ``example`` has the right one.
    """
    cfg = load_planner_config(planner)
    if cfg.local_controller is None or cfg.local_controller.name != controller:
        raise ConfigError(
            f"{role} planner {planner!r} has no {controller} local controller; "
            f"use a config with local_controller.name: {controller} ({example})"
        )
    return cfg, dict(cfg.local_controller.params)


class StallHandover:
    """Hands the wheel to the base when the correction holds the robot still while it would drive.

    A learned correction can cancel the tracker's command for good in a situation it was not
    trained on (a goal in a corner, 0.5 m from two walls: the robot stands 2 cm outside the
    arrival radius). When the robot has stood (measured |u| below ``still_speed``, commanded
    |u| too) for ``hold`` seconds while the base commands at least ``base_speed``, the base's
    command is executed for ``drive`` seconds (through the shield, when there is one). This is
    the learner's stall recovery, as the scripted stacks have theirs (``docs/rl.md``).

    Args:
        hold: seconds of standing still before the handover, s.
        drive: seconds the base then drives, s.
        still_speed: speed under which the robot counts as standing, m/s.
        base_speed: the base's commanded speed from which it counts as wanting to drive, m/s.

    Raises:
        ConfigError: a non-positive time or a negative speed.
    """

    def __init__(
        self, hold: float = 2.0, drive: float = 1.0, still_speed: float = 0.05,
        base_speed: float = 0.1,
    ) -> None:  # fmt: skip
        if hold <= 0 or drive <= 0 or still_speed < 0 or base_speed < 0:
            raise ConfigError(
                f"stall handover hold={hold}, drive={drive} must be > 0 and still_speed="
                f"{still_speed}, base_speed={base_speed} >= 0 (e.g. hold 2.0, drive 1.0)"
            )
        self.hold, self.drive = float(hold), float(drive)
        self.still_speed, self.base_speed = float(still_speed), float(base_speed)
        self.dt = 0.1
        self.held = 0.0
        self.left = 0.0
        self.count = 0

    def reset(self, dt: float) -> None:
        """Starts an episode with control period ``dt``."""
        self.dt = float(dt)
        self.held = self.left = 0.0
        self.count = 0

    def to_base(self, measured_v: float, base_v: float, command_v: float) -> bool:
        """Whether this step executes the base's command instead of the combined one."""
        if self.left > 0.0:
            self.left -= self.dt
            return True
        standing = abs(measured_v) < self.still_speed and abs(command_v) < self.still_speed
        self.held = self.held + self.dt if standing and base_v >= self.base_speed else 0.0
        if self.held >= self.hold - 1e-9:
            self.held, self.left = 0.0, self.drive - self.dt
            self.count += 1
            return True
        return False
