"""Scripted navigation policies: a global planner composed with a local controller.

The composition is principle 4 of docs/architecture.md.

``NavigationPolicy(global_planner, local_controller)`` implements
:class:`acodwa_env.policy.Policy`. It uses only what a real robot has: the floor plan
(``context.layout``), its own pose (``obs["pose"]``), its goal (``obs["goal"]``, robot frame) and
its lidar (``obs["lidar"]``):

- ``reset`` plans on ``context.layout.grid`` inflated by half the robot width plus
  ``inflation_margin`` (a no-op on 1 m cells, where aisle cell centres are 0.5 m from shelves; on
  0.5 m cells it blocks the cells beside shelves, whose centres are 0.25 m from them) from the
  start cell to the goal cell with a ``np.random.Generator`` seeded by ``seed``;
- ``act`` recovers the world goal from the pose and the robot-frame goal and replans when it moves
  (handling mode), picks the look-ahead target 1.5 m along the path (the final goal when the path
  is shorter), runs the local controller, and replans with the cells of dynamic lidar points marked
  blocked when the robot has been blocked (stopped by the tracker, DWA in recovery, or standing
  still away from the goal) for more than 3 s;
- without a global planner (plain DWA) the target is the final goal.

Fallbacks: an unreachable goal raises :class:`acodwa_env.errors.PlanningError` at ``reset``
(``on_unreachable="raise"``) or, with ``on_unreachable="straight"``, a straight line to the goal
is used; a failed replan keeps the previous path.
"""

from __future__ import annotations

import math
import time
import zlib
from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from acodwa_env.errors import ConfigError, PlanningError
from acodwa_env.geometry import wrap_angles
from acodwa_env.grid import Cell, OccupancyGrid
from acodwa_env.kinematics import DriveLimits, encode_action
from acodwa_env.metrics import convergence_iteration
from acodwa_env.policy import EpisodeContext
from baselines.global_planners.base import GlobalPlanner, PlanResult
from baselines.global_planners.postprocess import adjust_nodes, prune_line_of_sight
from baselines.local_controllers.aco_weights import GapPheromoneWeights
from baselines.local_controllers.objective import Decision
from baselines.local_controllers.obstacles import ObstacleSource
from baselines.local_controllers.scan import Scan, static_distance_field
from baselines.local_controllers.static_gap import gap_heuristic_weight
from baselines.local_controllers.traffic import TrafficRules


class LocalController(Protocol):
    """A local controller: the DWA or the pure-pursuit tracker."""

    def reset(self, context: EpisodeContext, *, rng: np.random.Generator | None = None) -> None:
        """Takes the robot model, the floor plan and a random stream for a new episode."""
        ...

    def compute(
        self,
        pose: ArrayLike,
        velocity: ArrayLike,
        target: ArrayLike,
        scan: Scan,
        *,
        goal: ArrayLike | None = None,
        path: NDArray[np.float64] | None = None,
        speed_cap: float | None = None,
    ) -> Decision:
        """One decision from the pose, the measured (v, ω), the carrot ``target`` and the scan.

        ``goal`` is the current goal, ``path`` the path ahead, ``speed_cap`` a speed limit from
        the path's corners (m/s).
        """
        ...


def speed_cap(
    position: NDArray[np.float64],
    goal: NDArray[np.float64],
    path: NDArray[np.float64] | None,
    limits: DriveLimits,
    goal_tolerance: float,
    corner_speed: float = 0.8,
    corner_margin: float = 0.0,
    corner_span: float = 0.0,
) -> float:
    """Highest speed from which the robot can still slow down for the goal and the turns ahead.

    The goal asks for √(2·a_brake·max(d_goal − tol/2, 0)); a corner at distance d that turns
    by Δψ ≥ 30° asks for √(v_c² + 2·a_brake·d) with v_c = corner_speed·(π/2)/|Δψ| (0.8 m/s at
    90°), with d shortened by ``corner_margin`` (a turn at the corner speed starts before the
    vertex: with α = 3 rad/s² a 90° turn takes ~1.4 s, ~0.6 m each side of it at 0.8 m/s).
    A corner's |Δψ| is the sum of the absolute vertex turns within ``corner_span`` metres from
    its first vertex (0: each vertex alone): a grid path turns 90° as two 45° vertices one
    diagonal step apart, which one vertex at a time reads as two 45° corners and a corner speed
    of twice 0.8 m/s; a jog to the next lane (45° one way, 45° back) is two turns as well
    (docs/planners_local.md, "Corners that grid paths split in two"). Not part of the paper: a
    DWA with min-max normalised velocity never slows down by itself.

    Returns:
        The cap in m/s (at most v_max).
    """
    a = limits.a_brake
    cap = math.sqrt(2 * a * max(float(np.hypot(*(goal - position))) - 0.5 * goal_tolerance, 0))
    if path is not None and len(path) >= 3:
        seg = np.diff(path, axis=0)
        length = np.hypot(seg[:, 0], seg[:, 1])
        if corner_span > 0:  # repeated points (the projection on a vertex) are no segment
            seg, length = seg[length > 1e-6], length[length > 1e-6]
        dist = np.cumsum(length)[:-1]  # along the path to each vertex
        signed = wrap_angles(np.diff(np.arctan2(seg[:, 1], seg[:, 0])))
        if corner_span > 0:
            total = np.concatenate([[0.0], np.cumsum(np.abs(signed))])
            end = np.searchsorted(dist, dist + corner_span, side="right")
            turn = total[end] - total[:-1]
        else:
            turn = np.abs(signed)
        sharp = (turn >= math.radians(30)) & (length[:-1] > 1e-6)
        if sharp.any():
            v_c = np.minimum(corner_speed * (math.pi / 2) / turn[sharp], limits.v_max)
            d = np.maximum(dist[sharp] - corner_margin, 0.0)
            cap = min(cap, float(np.sqrt(v_c**2 + 2 * a * d).min()))
    return min(cap, limits.v_max)


def _budget_key(planner: GlobalPlanner | None) -> str | None:
    """The name of the planner's iteration budget in its ``params`` (None if it has none)."""
    params = getattr(planner, "params", None)
    if isinstance(params, dict):
        for key in ("n_iterations", "n_generations"):
            if key in params:
                return key
    return None


def _local_seed(seed: int | None, agent: str) -> list[int] | None:
    """Seed of the local controller's generator: the episode seed mixed with the agent name.

    Robots given the same seed must still draw differently (who yields in a standoff).
    """
    if seed is None:
        return None
    return [int(seed), zlib.crc32(agent.encode()), 0xD3A]


def nearest_free(grid: OccupancyGrid, cell: Cell) -> Cell:
    """The free cell nearest to ``cell`` (itself if free)."""
    if grid.is_free(cell):
        return cell
    free = grid.free_cells()
    if free.size == 0:
        raise PlanningError("the inflated grid has no free cell; reduce the inflation")
    d = np.hypot(free[:, 0] - cell[0], free[:, 1] - cell[1])
    k = int(np.argmin(d))
    return int(free[k, 0]), int(free[k, 1])


class NavigationPolicy:
    """Global planner + local controller (ACO-DWA, ACO, GA, DWA, A*-DWA).

    Args:
        global_planner: a :class:`~baselines.global_planners.base.GlobalPlanner`, or None for
            plain DWA (heading target = final goal).
        local_controller: the DWA controller or the pure-pursuit tracker.
        name: policy name for stats.
        lookahead: distance of the target along the path, m.
        replan_block_time: blocked time that triggers a global replan, s.
        goal_change_tolerance: goal displacement that counts as a new goal, m.
        inflate: inflate the grid by half the robot width before planning.
        inflation_margin: added to that inflation, m: a path cell must leave this much room
            beside the robot (0.05 m, the controllers' footprint inflation).
        block_radius: dynamic lidar points closer than this are marked blocked on replanning, m.
        on_unreachable: ``"raise"`` (PlanningError at reset) or ``"straight"``.
        local_path_length: path length handed to the local controller (critics), m.
        corner_speed: speed at a 90° turn of the path, m/s (see :func:`speed_cap`).
        corner_margin: distance before a path vertex where the corner speed applies, m.
        corner_span: a corner's turn adds up the vertex turns this far along the path, m
            (see :func:`speed_cap`; 0: each vertex alone).
        obstacle_source: ``"lidar"``, ``"camera"`` or ``"fused"`` (see
            :mod:`baselines.local_controllers.obstacles`).
        track_obstacles: estimate the velocities of dynamic obstacles (the DWA predicts them).
        tracker: :class:`~baselines.local_controllers.obstacles.ObstacleTracker` parameters.
        traffic: :class:`~baselines.local_controllers.traffic.TrafficRules` parameters, or None
            (no keep-right, no yielding).
        regulated: slow down to v_max·cos α while the target is α off the heading.
        prune_margin: follow the global path with line-of-sight-redundant nodes removed
            (:func:`~baselines.global_planners.postprocess.prune_line_of_sight`, shortcuts
            keeping this static clearance, m); None follows every node. Plan statistics
            (length, turns) always describe the planner's own path.
        global_gap_heuristic: multiply the ACO heuristic by 1 − κ·ζ_static per cell
            (docs/algorithms.md §3.2, :mod:`~baselines.local_controllers.static_gap`); needs a
            planner with ``heuristic_weight`` (ACO).
        gap_kappa: κ of the gap heuristic.
        gap_radius: sensing radius of ζ_static, m.
        replan_iterations: iteration budget of every global plan after the first of an
            episode (new tasks in handling mode, blocked replans); the first plan keeps the
            planner's full budget (the paper's 800, whose convergence the evaluation reports).
            None: every plan uses the full budget. Needs a planner with an iteration budget
            (ACO ``n_iterations``, GA ``n_generations``).
        adjust_threshold: eq (10) of the paper on the followed path: every interior node
            whose static clearance is under this (m) is shifted along the clearance gradient,
            at most half a cell per pass, three passes, a shift kept only when the node and
            both its segments get no less clear
            (:func:`~baselines.global_planners.postprocess.adjust_nodes`). On 1 m cells a path
            in a 2 m aisle runs along one of its two cell columns, 0.5 m from a shelf face; the
            adjustment moves it to the aisle's middle. None: the nodes stay at cell centres.
            Plan statistics (length, turns) describe the planner's own path.
    """

    def __init__(
        self,
        global_planner: GlobalPlanner | None,
        local_controller: LocalController,
        *,
        name: str = "navigation",
        lookahead: float = 1.5,
        replan_block_time: float = 3.0,
        goal_change_tolerance: float = 0.5,
        inflate: bool = True,
        inflation_margin: float = 0.05,
        block_radius: float = 3.0,
        on_unreachable: str = "raise",
        local_path_length: float = 8.0,
        corner_speed: float = 0.8,
        corner_margin: float = 0.0,
        corner_span: float = 1.5,
        obstacle_source: str = "lidar",
        track_obstacles: bool = True,
        tracker: Mapping[str, float] | None = None,
        traffic: Mapping[str, float] | None = None,
        regulated: bool = True,
        prune_margin: float | None = None,
        global_gap_heuristic: bool = False,
        gap_kappa: float = 0.5,
        gap_radius: float = 3.0,
        replan_iterations: int | None = None,
        adjust_threshold: float | None = None,
    ) -> None:
        if lookahead <= 0 or replan_block_time <= 0:
            raise ConfigError(f"lookahead and replan_block_time must be > 0, got {lookahead}")
        if on_unreachable not in ("raise", "straight"):
            raise ConfigError(
                f"on_unreachable must be 'raise' or 'straight', got {on_unreachable!r}"
            )
        self.global_planner = global_planner
        self.local = local_controller
        self.name = name
        self.lookahead = lookahead
        self.replan_block_time = replan_block_time
        self.goal_change_tolerance = goal_change_tolerance
        self.inflate = inflate
        if not inflation_margin >= 0:
            raise ConfigError(f"inflation_margin must be >= 0 m, got {inflation_margin!r}")
        self.inflation_margin = inflation_margin
        self.block_radius = block_radius
        self.local_path_length = local_path_length
        self.corner_speed, self.corner_margin = corner_speed, corner_margin
        if not corner_span >= 0:
            raise ConfigError(f"corner_span must be >= 0 m, got {corner_span!r}")
        self.corner_span = corner_span
        self.on_unreachable = on_unreachable
        self.regulated, self.prune_margin = regulated, prune_margin
        if adjust_threshold is not None and not adjust_threshold > 0:
            raise ConfigError(f"adjust_threshold must be > 0 m or None, got {adjust_threshold!r}")
        self.adjust_threshold = adjust_threshold
        if global_gap_heuristic and not hasattr(global_planner, "heuristic_weight"):
            raise ConfigError("global_gap_heuristic needs the ACO global planner")
        self.global_gap_heuristic, self.gap_kappa = global_gap_heuristic, gap_kappa
        self.gap_radius = gap_radius
        self._budget_key = _budget_key(global_planner)
        if replan_iterations is not None:
            if isinstance(replan_iterations, bool) or int(replan_iterations) != replan_iterations:
                raise ConfigError(f"replan_iterations must be an int, got {replan_iterations!r}")
            if replan_iterations < 1:
                raise ConfigError(f"replan_iterations must be >= 1, got {replan_iterations}")
            if self._budget_key is None:
                raise ConfigError(
                    "replan_iterations needs a global planner with an iteration budget "
                    "(ACO n_iterations, GA n_generations)"
                )
            replan_iterations = int(replan_iterations)
        self.replan_iterations = replan_iterations
        try:
            self.source = ObstacleSource(
                obstacle_source, track=track_obstacles, tracker=dict(tracker or {})
            )
            self.traffic = None if traffic is None else TrafficRules(**traffic)
        except TypeError as exc:
            raise ConfigError(f"navigation.tracker / navigation.traffic: {exc}") from None
        self.context: EpisodeContext | None = None
        self._rng = np.random.default_rng()

    # ------------------------------------------------------------------ episode
    def reset(self, context: EpisodeContext, *, seed: int | None = None) -> None:
        """Plans globally from the start to the first goal and resets the local controller.

        Raises:
            PlanningError: if the goal cannot be reached and ``on_unreachable == "raise"``.
        """
        self.context = context
        self.grid_name = context.layout.name
        self._rng = np.random.default_rng(seed)
        grid = context.layout.grid
        radius = 0.5 * context.robot.width + self.inflation_margin
        self.grid = grid.inflated(radius) if self.inflate else grid
        self.field = static_distance_field(grid)
        self._heuristic_weight = None
        if self.global_gap_heuristic:  # static map only: the same for every episode on it
            self._heuristic_weight = gap_heuristic_weight(
                self.grid, self.gap_kappa, self.gap_radius
            )
        # the DWA's stall escape draws who yields in a standoff from this stream
        self.local.reset(context, rng=np.random.default_rng(_local_seed(seed, context.agent)))
        self.source.reset()
        self.goal = np.asarray(context.goal, dtype=np.float64)
        self.plans: list[dict[str, Any]] = []
        self.local_times: list[float] = []
        self.decision: Decision | None = None
        self._blocked = 0.0
        self._time = 0.0
        self.path: NDArray[np.float64] | None = None
        self._plan(np.asarray(context.start[:2], dtype=np.float64), reason="reset")

    def _plan(
        self,
        position: NDArray[np.float64],
        *,
        reason: str,
        blocked: NDArray[np.float64] | None = None,
    ) -> None:
        self._seg = 0
        if self.global_planner is None:
            self.path = None
            return
        grid = self.grid
        start = nearest_free(grid, grid.world_to_cell(*position))
        goal = nearest_free(grid, grid.world_to_cell(*self.goal))
        if blocked is not None and blocked.size:
            grid = grid.with_blocked(blocked, keep=(start, goal))
        try:
            result = self._run_planner(grid, start, goal, first=reason == "reset")
        except PlanningError as exc:
            if reason == "replan" and self.path is not None:
                return  # keep the previous path
            if self.on_unreachable == "raise":
                raise PlanningError(
                    f"{self.name}: no global path from {tuple(position)} (cell {start}) to goal "
                    f"{tuple(self.goal)} (cell {goal}) on layout {self.grid_name!r}: "
                    f"{exc}; choose a reachable goal or set on_unreachable='straight'"
                ) from exc
            self.path = np.stack([position, self.goal])
            self.plans.append({"reason": reason, "fallback": "straight"})
            return
        pts = np.asarray(result.points, dtype=np.float64).copy()
        pts[-1] = self.goal  # the goal itself, not its cell centre
        if self.adjust_threshold is not None:  # eq (10), start and goal fixed
            shift = 0.5 * self.grid.resolution
            pts = adjust_nodes(pts, self.field, threshold=self.adjust_threshold, max_shift=shift)
        if self.prune_margin is not None:
            pts = prune_line_of_sight(pts, self.field, margin=self.prune_margin)
        self.path = pts
        self.plans.append(self._plan_stats(result, reason))

    def _run_planner(
        self, grid: OccupancyGrid, start: Cell, goal: Cell, *, first: bool
    ) -> PlanResult:
        """One global plan; after the first of the episode with ``replan_iterations``."""
        planner, key = self.global_planner, self._budget_key
        assert planner is not None, "a plan needs a global planner"
        budget = None
        if not first and self.replan_iterations is not None and key is not None:
            budget = min(self.replan_iterations, int(planner.params[key]))  # type: ignore[attr-defined]
        extra: dict[str, Any] = {}
        if self._heuristic_weight is not None:
            extra["heuristic_weight"] = self._heuristic_weight
        return planner.plan(grid, start, goal, self._rng, iterations=budget, **extra)

    @staticmethod
    def _plan_stats(r: PlanResult, reason: str) -> dict[str, Any]:
        trace = np.asarray(r.trace, dtype=np.float64)
        conv = r.info.get("convergence_iteration", convergence_iteration(trace))
        return {
            "reason": reason,
            "cells": np.asarray(r.cells).tolist(),
            "length": float(r.length),
            "trace": trace.tolist(),
            "mean_trace": np.asarray(r.mean_trace, dtype=np.float64).tolist(),
            "iterations": int(r.iterations),
            "wall_time": float(r.wall_time),
            "convergence_iteration": conv,
            "turns": r.info.get("turns"),
        }

    # ------------------------------------------------------------------ path following
    def _target(self, p: NDArray[np.float64]) -> tuple[NDArray[np.float64], bool]:
        """Look-ahead point along the path and whether it is the final goal."""
        path = self.path
        if path is None or len(path) < 2:
            return self.goal, True
        a, b = path[:-1], path[1:]
        lo, hi = self._seg, min(self._seg + 8, len(a))
        ab = b[lo:hi] - a[lo:hi]
        t = np.clip(((p - a[lo:hi]) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
        proj = a[lo:hi] + t[:, None] * ab
        k = int(np.argmin(np.hypot(*(proj - p).T)))
        self._seg = lo + k
        remaining, point, seg = self.lookahead, proj[k], self._seg
        while seg < len(a):
            step = float(np.hypot(*(b[seg] - point)))
            if step >= remaining:
                return point + (b[seg] - point) * (remaining / max(step, 1e-12)), False
            remaining -= step
            point, seg = b[seg], seg + 1
        return self.goal, True

    def _local_path(self, pose: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """The path from the robot's projection over the next ``local_path_length`` metres."""
        if self.path is None or len(self.path) < 2:
            return None
        a, b = self.path[self._seg], self.path[self._seg + 1]
        ab = b - a
        t = float(np.clip(np.dot(pose[:2] - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0))
        pts = [a + t * ab]
        total = 0.0
        for q in self.path[self._seg + 1 :]:
            total += float(np.hypot(*(q - pts[-1])))
            pts.append(q)
            if total > self.local_path_length:
                break
        return np.asarray(pts)

    # ------------------------------------------------------------------ acting
    def act(self, observation: Mapping[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        """Maps one observation to a normalised action (``encode_action(v, ω)``)."""
        if self.context is None:
            raise RuntimeError(f"{self.name}: call reset(context, seed=...) before act()")
        ctx = self.context
        pose = np.asarray(observation["pose"], dtype=np.float64)
        vel = np.asarray(observation["velocity"], dtype=np.float64)
        g = np.asarray(observation["goal"], dtype=np.float64)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        goal = pose[:2] + np.array([c * g[0] - s * g[1], s * g[0] + c * g[1]])
        t0 = time.perf_counter()
        if np.hypot(*(goal - self.goal)) > self.goal_change_tolerance:
            self.goal = goal
            self._blocked = 0.0
            self._plan(pose[:2], reason="new_goal")
        scan = self.source.scan(
            dict(observation), pose, ctx.ray_angles, ctx.lidar.range, self.field, self._time
        )
        target, final = self._target(pose[:2])
        local_path = self._local_path(pose)
        lim, tol = ctx.robot.limits, ctx.goal_tolerance
        cap = speed_cap(pose[:2], self.goal, local_path, lim, tol, self.corner_speed,
                        self.corner_margin, self.corner_span)  # fmt: skip
        if self.traffic is not None and not final:
            target, traffic_cap = self.traffic.apply(
                pose, float(vel[0]), target, scan.dynamic_points, scan.dynamic_velocities,
                self.field,
            )  # fmt: skip
            cap = cap if traffic_cap is None else min(cap, traffic_cap)
        if self.path is not None and self.regulated:  # slow down while the target is off-axis
            alpha = math.atan2(target[1] - pose[1], target[0] - pose[0]) - pose[2]
            cap = min(cap, max(ctx.robot.limits.v_max * math.cos(alpha), 0.0))
        # the DWA gets the goal on the final approach only; the tracker's stop check always
        wants_goal = final or getattr(self.local, "wants_goal", False)
        self.decision = self.local.compute(
            pose,
            vel,
            target,
            scan,
            goal=self.goal if wants_goal else None,
            path=local_path,
            speed_cap=cap,
        )
        d = self.decision
        far = np.hypot(*(self.goal - pose[:2])) > max(2 * ctx.goal_tolerance, 0.5)
        still = abs(vel[0]) < 0.05 and d.v < 0.05 and abs(d.w) < 0.1
        # commanding motion without moving: pushing against a robot or a shelf corner (the
        # tracker's turn in place is never stopped by its TTC check)
        pushing = abs(vel[0]) < 0.05 and abs(vel[1]) < 0.1 and (d.v > 0.1 or abs(d.w) > 0.3)
        stuck = (d.recovery is not None or still or pushing) and far
        self._blocked = self._blocked + ctx.dt if stuck else 0.0
        if self._blocked > self.replan_block_time and self.global_planner is not None:
            near = scan.dynamic_points
            near = near[np.hypot(*(near - pose[:2]).T) < self.block_radius] if near.size else near
            self._plan(pose[:2], reason="replan", blocked=near)
            self._blocked = 0.0
        self.local_times.append(time.perf_counter() - t0)
        self._time += ctx.dt
        return encode_action(d.v, d.w, ctx.robot.limits)

    # ------------------------------------------------------------------ reporting
    def stats(self) -> dict[str, Any]:
        """Global plans (cells, length, trace, wall time, convergence) and local step times."""
        times = np.asarray(self.local_times) * 1e3
        first = self.plans[0] if getattr(self, "plans", None) else None
        return {
            "policy": self.name,
            "global_plan": first,
            "plans": list(getattr(self, "plans", [])),
            "n_replans": max(len(getattr(self, "plans", [])) - 1, 0),
            "local_times_ms": times.tolist(),
            "local_time_mean_ms": float(times.mean()) if times.size else None,
            "local_time_p95_ms": float(np.percentile(times, 95)) if times.size else None,
        }

    def overlay(self) -> dict[str, list[Any]]:
        """Planned path, chosen local trajectory and, for ACO-DWA, gap pheromone markers."""
        polylines: list[Any] = []
        markers: list[Any] = []
        if self.path is not None:
            polylines.append((self.path.copy(), (40, 110, 255)))
        decision = getattr(self, "decision", None)
        if decision is not None:
            polylines.append((decision.trajectory.copy(), (40, 200, 60)))
        adapter = getattr(self.local, "weight_adapter", None)
        if isinstance(adapter, GapPheromoneWeights):
            for gap in adapter.gaps:
                tau = adapter.pheromone.get(gap.key, adapter.tau0_g)
                mid = 0.5 * (gap.a + gap.b)
                red = (int(255 * tau), int(80 * (1 - tau)), int(255 * (1 - tau)))
                markers.append((float(mid[0]), float(mid[1]), 0.1 + 0.2 * tau, red))
        return {"polylines": polylines, "markers": markers}
