"""``aco_ppo``'s global layer: the robot's own ACO path, its waypoints ahead and its progress.

:class:`PathFollower` plans with the global planner of a ``baselines`` planner config
(``configs/planners/aco_dwa.yaml`` by default: the same ACO, 50 ants x 800 iterations, and the
same replanning as ``aco_dwa``: a new goal plans again, and so does a robot blocked for
``navigation.replan_block_time`` seconds, with the dynamic lidar points nearby marked blocked;
every plan after the first of an episode runs ``navigation.replan_iterations`` iterations). It
uses only what a real robot has: the floor plan, its own pose, its goal and its lidar.

Each step it projects the robot onto the path (a window of segments after the last projection,
as :class:`~baselines.navigation_policy.NavigationPolicy` does) and returns the learner's extra
features: the next ``n_waypoints`` points of the path at ``spacing`` metres of arc length ahead
of the projection (the goal once the path ends), in the robot frame divided by
``n_waypoints * spacing`` and clipped to [-1, 1], then the progress along the path (arc length of
the projection / path length, in [0, 1]).

Plan cache: ACO plans take 0.1-0.4 s on the paper site, longer than hundreds of env steps. With
``cache=True`` (training) a plan without blocked cells is stored per (layout, start cell, goal
cell) in the process and reused; in handling mode the stations repeat, so after the first tasks
almost every plan is a hit. Evaluation plans every task afresh (``cache=False``) with the
episode's seeded random stream, as the scripted stacks do.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError, PlanningError
from acodwa_env.grid import Cell
from acodwa_env.policy import EpisodeContext
from baselines.global_planners.base import GlobalPlanner
from baselines.local_controllers.scan import process_scan, static_distance_field
from baselines.navigation_policy import nearest_free
from baselines.registry import build_global_planner, load_planner_config

#: Segments searched after the last projection (a path does not jump further in one step).
WINDOW = 8
#: Below this speed (m/s) and turn rate (rad/s) the robot counts as standing still.
STILL_V, STILL_W = 0.05, 0.1

_PLAN_CACHE: dict[tuple[str, str, Cell, Cell], NDArray[np.float64]] = {}
"""Plans per (planner config, layout, start cell, goal cell), filled with ``cache=True``."""


def n_features(n_waypoints: int, residual: bool = False) -> int:
    """Features ``aco_ppo`` appends: 2 per waypoint, the progress, the base's (v, ω).

    The base command (2 features) comes last and only with ``residual`` (:mod:`agents.residual`).
    """
    return 2 * n_waypoints + 1 + (2 if residual else 0)


class PathFollower:
    """The global ACO path of one robot, its waypoints ahead and its progress.

    Args:
        planner: planner config name (``configs/planners/<name>.yaml``) whose
            ``global_planner`` and ``navigation`` (inflation, replanning) are used.
        planner_overrides: dotted overrides of that config.
        n_waypoints: waypoints in the features (K).
        spacing: arc length between waypoints, m.
        cache: reuse plans without blocked cells per (layout, start cell, goal cell).

    Raises:
        ConfigError: an unknown planner, one without a global planner, or bad K / spacing.
    """

    def __init__(
        self,
        planner: str = "aco_dwa",
        planner_overrides: Mapping[str, Any] | None = None,
        *,
        n_waypoints: int = 5,
        spacing: float = 1.0,
        cache: bool = False,
    ) -> None:
        if isinstance(n_waypoints, bool) or int(n_waypoints) != n_waypoints or n_waypoints < 1:
            raise ConfigError(f"path.n_waypoints must be an int >= 1, got {n_waypoints!r}")
        if not spacing > 0:
            raise ConfigError(f"path.spacing must be > 0 m, got {spacing!r}")
        cfg = load_planner_config(planner, dict(planner_overrides or {}))
        if cfg.global_planner is None:
            raise ConfigError(
                f"planner {planner!r} has no global_planner: aco_ppo follows a global path; "
                "use a config with one (aco_dwa)"
            )
        self.planner_name = planner
        self.key = f"{planner}:{sorted(dict(planner_overrides or {}).items())}"
        self.planner: GlobalPlanner = build_global_planner(cfg.global_planner)
        nav = cfg.navigation
        self.inflation_margin = nav.inflation_margin if nav.inflate else None
        self.replan_block_time = nav.replan_block_time
        self.goal_change_tolerance = nav.goal_change_tolerance
        self.block_radius = nav.block_radius
        self.replan_iterations = nav.replan_iterations
        self.n_waypoints, self.spacing, self.cache = int(n_waypoints), float(spacing), cache
        self.context: EpisodeContext | None = None
        self.path: NDArray[np.float64] | None = None
        self.n_plans = 0
        self.n_cache_hits = 0

    # ------------------------------------------------------------------ planning
    def reset(self, context: EpisodeContext, *, seed: int | None = None) -> None:
        """Plans from the start to the first goal."""
        self.context = context
        self._rng = np.random.default_rng(seed)
        grid = context.layout.grid
        if self.inflation_margin is not None:
            grid = grid.inflated(0.5 * context.robot.width + self.inflation_margin)
        self.grid = grid
        self.field = static_distance_field(context.layout.grid)
        self.goal = np.asarray(context.goal, dtype=np.float64)
        self.n_plans = self.n_cache_hits = 0
        self._blocked = 0.0
        self.replanned = False
        self._plan(np.asarray(context.start[:2], dtype=np.float64), first=True)

    def _plan(
        self,
        position: NDArray[np.float64],
        *,
        first: bool = False,
        blocked: NDArray[np.float64] | None = None,
    ) -> None:
        grid = self.grid
        start = nearest_free(grid, grid.world_to_cell(*position))
        goal = nearest_free(grid, grid.world_to_cell(*self.goal))
        assert self.context is not None
        key = (self.key, self.context.layout.name, start, goal)
        if blocked is not None and blocked.size:
            grid = grid.with_blocked(blocked, keep=(start, goal))
        elif self.cache and key in _PLAN_CACHE:
            self.n_cache_hits += 1
            self._set_path(_PLAN_CACHE[key].copy())
            return
        budget = None if first or self.replan_iterations is None else self.replan_iterations
        try:
            result = self.planner.plan(grid, start, goal, self._rng, iterations=budget)
        except PlanningError:
            if blocked is not None and self.path is not None:
                return  # a failed replan keeps the previous path
            self._set_path(np.stack([position, self.goal]))  # straight to the goal
            return
        self.n_plans += 1
        pts = np.asarray(result.points, dtype=np.float64).copy()
        if self.cache and (blocked is None or not blocked.size):
            _PLAN_CACHE[key] = pts.copy()
        self._set_path(pts)

    def _set_path(self, pts: NDArray[np.float64]) -> None:
        pts[-1] = self.goal  # the goal itself, not its cell centre
        if len(pts) < 2:
            pts = np.stack([pts[0], self.goal])
        self.path = pts
        self._seg, self.progress, self.replanned = 0, 0.0, True
        seg = np.hypot(*np.diff(pts, axis=0).T)
        self._cum = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self._cum[-1])
        self.remaining: float | None = None  # set by the first update on this path

    # ------------------------------------------------------------------ following
    def update(self, observation: Mapping[str, NDArray[np.float32]]) -> float:
        """Replans if needed, projects the robot on the path; returns the progress gained, m.

        The progress is measured on the distance still to go, ``remaining = (path length -
        arc length of the projection) + distance from the projection``: driving along the path
        gains, drifting off it or past the goal loses (a potential, so the shaping keeps the
        optimal policy). The gain is 0 on the first update of a new path.
        """
        if self.context is None or self.path is None:
            raise RuntimeError("aco_ppo: no global path yet; call reset(context, seed=...) first")
        pose = np.asarray(observation["pose"], dtype=np.float64)
        vel = np.asarray(observation["velocity"], dtype=np.float64)
        g = np.asarray(observation["goal"], dtype=np.float64)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        goal = pose[:2] + np.array([c * g[0] - s * g[1], s * g[0] + c * g[1]])
        self.replanned = False
        if np.hypot(*(goal - self.goal)) > self.goal_change_tolerance:
            self.goal = goal
            self._blocked = 0.0
            self._plan(pose[:2])
        ctx = self.context
        far = np.hypot(*(self.goal - pose[:2])) > max(2 * ctx.goal_tolerance, 0.5)
        still = abs(vel[0]) < STILL_V and abs(vel[1]) < STILL_W
        self._blocked = self._blocked + ctx.dt if still and far else 0.0
        if self._blocked > self.replan_block_time:
            scan = process_scan(
                observation["lidar"], ctx.ray_angles, pose, ctx.lidar.range, self.field
            )
            near = scan.dynamic_points
            near = near[np.hypot(*(near - pose[:2]).T) < self.block_radius] if near.size else near
            self._plan(pose[:2], blocked=near)
            self._blocked = 0.0
        before = self.remaining
        self.progress, cross = self._project(pose[:2])
        self.remaining = self.length - self.progress + cross
        return 0.0 if self.replanned or before is None else before - self.remaining

    def _project(self, p: NDArray[np.float64]) -> tuple[float, float]:
        """(arc length of the projection, distance from it); segments ``_seg + [0, WINDOW)``."""
        path = self.path
        assert path is not None
        a, b = path[:-1], path[1:]
        lo, hi = self._seg, min(self._seg + WINDOW, len(a))
        ab = b[lo:hi] - a[lo:hi]
        t = np.clip(((p - a[lo:hi]) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
        proj = a[lo:hi] + t[:, None] * ab
        dist = np.hypot(*(proj - p).T)
        k = int(np.argmin(dist))
        self._seg = lo + k
        return float(self._cum[self._seg] + t[k] * np.hypot(*ab[k])), float(dist[k])

    def point_ahead(self, distance: float) -> tuple[NDArray[np.float64], bool]:
        """The point ``distance`` m of arc length past the projection; True if it is the goal.

        The goal is returned once the path ends sooner (a tracker's look-ahead target).
        """
        s = self.progress + float(distance)
        if s >= self.length:
            return self.goal.copy(), True
        return self._at(s), False

    def _at(self, s: float) -> NDArray[np.float64]:
        """The path point at arc length ``s``."""
        path = self.path
        assert path is not None
        return np.array([np.interp(s, self._cum, path[:, 0]), np.interp(s, self._cum, path[:, 1])])

    def path_ahead(self, length: float) -> NDArray[np.float64]:
        """The path from the projection over the next ``length`` m (its vertices in between)."""
        path = self.path
        assert path is not None
        s0 = self.progress
        start = self._at(s0)
        inside = (self._cum > s0) & (self._cum <= s0 + float(length))
        return np.vstack([start, path[inside]])

    def features(self, pose: NDArray[np.floating]) -> NDArray[np.float32]:
        """K waypoints ahead in the robot frame (/ K·spacing) and the progress (see module)."""
        path = self.path
        assert path is not None
        s = self.progress + self.spacing * np.arange(1, self.n_waypoints + 1)
        x = np.interp(s, self._cum, path[:, 0])
        y = np.interp(s, self._cum, path[:, 1])
        dx, dy = x - float(pose[0]), y - float(pose[1])
        c, sn = math.cos(float(pose[2])), math.sin(float(pose[2]))
        scale = self.n_waypoints * self.spacing
        local = np.stack([c * dx + sn * dy, -sn * dx + c * dy], axis=1).reshape(-1) / scale
        done = self.progress / self.length if self.length > 0 else 1.0
        out = np.concatenate([np.clip(local, -1.0, 1.0), [min(max(done, 0.0), 1.0)]])
        return out.astype(np.float32)

    def stats(self) -> dict[str, Any]:
        """Plans run, cache hits and the current path length."""
        return {
            "planner": self.planner_name,
            "n_plans": self.n_plans,
            "n_cache_hits": self.n_cache_hits,
            "path_length": getattr(self, "length", None),
        }
