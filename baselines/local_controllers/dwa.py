"""Dynamic Window Approach (Fox, Burgard & Thrun 1997), eqs (14)-(18).

The equations are read as corrected in docs/algorithms.md §3.1.

One decision, vectorised over all candidates:

1. U_S (eq 14): u ∈ [v_min, v_max], ω ∈ [−ω_max, ω_max].
2. U_d (eq 16): u ∈ [u_c − a_brake·Δt, u_c + a_lin·Δt], ω ∈ [ω_c − α·Δt, ω_c + α·Δt]; sample
   n_u × n_ω (9 × 21) on U_S ∩ U_d.
3. Roll every candidate out for T = 2 s at 0.1 s (exact constant-(u, ω) arcs), footprint
   clearance against the static distance field and the dynamic points, predicted along their
   tracked velocities (:mod:`~baselines.local_controllers.rollouts`; numba kernel by default,
   numpy reference with ``backend="numpy"``).
4. U_a (eq 15 corrected): u ≤ √(2·a_brake·d_free), d_free the arc length to the first contact;
   optionally |ω| ≤ √(2·α·φ_free) with φ_free = |ω|·t_hit. U = U_S ∩ U_a ∩ U_d (eq 17).
5. Critic scores (eq 18 corrected), min-max (or sum) normalised over U, weighted sum
   G = l·h̃ + m·c̃ + n·ṽ with l + m + n = 1; optional 3 × 3 box smoothing over the (u, ω) grid.
   A weight adapter (the improved ACO-DWA, eqs 19-22) may replace (l, m, n) each step.
6. U = ∅: brake at a_brake along the current arc; after a 2 s stall rotate in place towards the
   target.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.kinematics import DriveLimits
from acodwa_env.policy import EpisodeContext
from baselines.local_controllers import kernels
from baselines.local_controllers.critics import (
    CriticContext,
    Footprint,
    Rollouts,
    field_at,
    footprint_clearance,
    make_critic,
)
from baselines.local_controllers.escape import ADVANCE, StallEscape
from baselines.local_controllers.objective import (
    NOMINAL_WEIGHTS,
    Decision,
    WeightAdapter,
    normalise,
    smooth,
)
from baselines.local_controllers.rollouts import (
    BACKENDS,
    CONTACT_GUARD,
    CandidateTerms,
    RolloutEvaluator,
    last_free_time,
    rollout,
)
from baselines.local_controllers.scan import Scan, static_distance_field

MIN_SPAN: dict[str, float] = {"heading": 0.3, "clearance": 0.3}
SCORINGS = ("kernel", "reference")
#: the critics that the candidate kernel computes
_KERNEL_CRITICS = frozenset(("heading", "clearance", "velocity"))

#: the body's least clearance over an escape's alignment turn, sampled every 0.05 rad, m: the
#: distance field under-reads a shelf corner by up to about 2 cm, more than ``CONTACT_GUARD``
SWEEP_GUARD = 0.03
#: the largest turn rate of the escape's drive out of a tight spot (one step of α·Δt), rad/s
ADVANCE_TURN = 0.3

__all__ = ["NOMINAL_WEIGHTS", "Decision", "DynamicWindowController", "normalise", "rollout"]


class DynamicWindowController:
    """The DWA local controller (eqs 14-18, docs/algorithms.md §1.6 defaults).

    Args:
        n_v: linear velocity samples across U_d (n_u).
        n_w: angular velocity samples across U_d (n_ω).
        horizon: prediction horizon T, s.
        rollout_dt: rollout sample step, s.
        weights: critic name -> weight; normalised to sum 1 (l, m, n).
        normalisation: ``"minmax"`` or ``"sum"``.
        smoothing: 3 × 3 box blur of G over the (u, ω) grid (eq 18's σ).
        c_max: clearance clip, m.
        angular_admissibility: also require |ω| ≤ √(2·α·φ_free).
        reaction: add one control period of travel to the braking distance of eq (15).
        prefer_collision_free: restrict U to candidates without contact over the horizon when
            any exists; eq (15)'s braking condition alone is the fallback tier. Eq (15) is a
            one-shot guarantee: a sample step of 0.12 m at speed, the 0.05 m field and the real
            drive's small deviations make a candidate that was just admissible inadmissible
            one step later, and braking then ends at a shelf corner.
        clearance_floor: a clearance (m, beyond the inflation) that the objective cannot trade
            away: when U holds candidates whose predicted clearance stays at least
            min(``clearance_floor``, the clearance now), U is restricted to them (and to the
            turns in place, u = 0, which eq 15's angular condition governs), before the weights
            (fixed or adapted by the gap pheromone) rank what is left. 0: off.
        stall_time: seconds of stall (U empty or standing still) before rotating in place.
        turn_done: a stall turn ends when the target is this close to the heading, rad.
        turn_check: a stall turn must be clear over this many radians ahead, rad.
        yield_probability: probability that a robot boxed in after a stall yields (drives away
            to make room) rather than stands; drawn from ``rng`` (seeded by the policy).
        force_after: escapes without progress before the robot forces a turn in place.
        inflation: footprint inflation, m.
        n_circles: circles covering the footprint.
        dynamic_inflation: extra margin around dynamic points, m.
        inflation_rate: growth of the dynamic margin per second of prediction, m/s.
        predict_dynamic: move dynamic points along their estimated velocities in the rollout.
        dynamic_ttc: remove from U every candidate whose footprint comes within the dynamic
            margin of a (predicted) dynamic obstacle in less than this many seconds, in every
            tier (no eq-15 exemption: braking does not stop an obstacle that moves towards the
            robot). When U is then empty the robot brakes and waits (the tracker's TTC stop);
            rotation in place is also checked. None: off (the eq-15 tier may approach a robot).
        dynamic_brake: cap the speed so that the robot can stop before a dynamic obstacle in
            the corridor ahead (points within half the width + ``dynamic_brake_corridor`` of the
            heading line): u ≤ √(2·a_brake·(d − buffer)) with d the gap from the front edge and
            buffer ``dynamic_brake_buffer``; an obstacle closing in (tracked velocity along the
            line < −0.2 m/s) halves the available distance (both robots brake). Off: the
            speed cap comes from the path only.
        dynamic_brake_corridor: lateral margin of that corridor, m.
        dynamic_brake_buffer: distance kept to the obstacle after braking, m.
        hard_speed_cap: remove candidates faster than ``speed_cap`` from U (the slowest row of
            the window stays when braking cannot reach the cap in one step); the velocity
            critic alone is a soft preference that the robot overrides at corners.
        min_span: per critic, the smallest min-max denominator (see :func:`normalise`); default
            heading 0.3 rad, clearance 0.3 m.
        backend: ``"numba"`` (compiled kernel) or ``"numpy"`` (readable reference).
        scoring: ``"kernel"``: with the numba backend, the rollouts, the critics, eq (15) and the
            choice of eq (18) in numba kernels (the default critics, min-max, no smoothing; any
            other configuration uses the reference); ``"reference"``: the numpy critics and
            objective. Both give bit-identical scores and decisions (tests/test_dwa_kernels.py).
        heading_margin: see :class:`~baselines.local_controllers.critics.HeadingCritic`, m.
        lookahead: carrot distance along the path for the heading critic, m.
        heading_carrot: heading against a carrot ahead of each end pose (see HeadingCritic).
        field_resolution: distance field spacing, m.
        weight_adapter: optional :class:`WeightAdapter` (the improved ACO-DWA).
    """

    def __init__(
        self,
        *,
        n_v: int = 9,
        n_w: int = 21,
        horizon: float = 2.0,
        rollout_dt: float = 0.1,
        weights: Mapping[str, float] | None = None,
        normalisation: str = "minmax",
        smoothing: bool = False,
        c_max: float = 1.5,
        angular_admissibility: bool = True,
        prefer_collision_free: bool = True,
        clearance_floor: float = 0.0,
        reaction: bool = True,
        stall_time: float = 2.0,
        turn_done: float = 0.35,
        turn_check: float = 1.0,
        yield_probability: float = 0.5,
        force_after: int = 2,
        inflation: float = 0.05,
        n_circles: int = 3,
        dynamic_inflation: float = 0.05,
        inflation_rate: float = 0.0,
        predict_dynamic: bool = True,
        dynamic_ttc: float | None = None,
        dynamic_brake: bool = False,
        dynamic_brake_corridor: float = 0.3,
        dynamic_brake_buffer: float = 0.4,
        hard_speed_cap: bool = True,
        min_span: Mapping[str, float] | None = None,
        backend: str = "numba",
        scoring: str = "kernel",
        heading_margin: float = 0.5,
        lookahead: float = 1.5,
        heading_carrot: bool = False,
        field_resolution: float = 0.05,
        weight_adapter: WeightAdapter | None = None,
    ) -> None:
        if n_v < 1 or n_w < 1:
            raise ConfigError(f"n_v and n_w must be >= 1, got {n_v}, {n_w}")
        if not (horizon > 0 and rollout_dt > 0 and rollout_dt <= horizon):
            raise ConfigError(f"need 0 < rollout_dt <= horizon, got {rollout_dt}, {horizon}")
        if normalisation not in ("minmax", "sum"):
            raise ConfigError(f"normalisation must be 'minmax' or 'sum', got {normalisation!r}")
        if dynamic_ttc is not None and not dynamic_ttc > 0:
            raise ConfigError(f"dynamic_ttc must be > 0 or None, got {dynamic_ttc}")
        if backend not in BACKENDS:
            raise ConfigError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if scoring not in SCORINGS:
            raise ConfigError(f"scoring must be one of {SCORINGS}, got {scoring!r}")
        w = dict(NOMINAL_WEIGHTS if weights is None else weights)
        if not w or any(not (val >= 0 and math.isfinite(val)) for val in w.values()):
            raise ConfigError(f"critic weights must be finite and >= 0, got {w}")
        total = sum(w.values())
        if total <= 0:
            raise ConfigError(f"critic weights must not all be zero, got {w}")
        self.weights = {k: v / total for k, v in w.items()}
        self.critics = {name: make_critic(name) for name in self.weights}
        self.n_v, self.n_w = int(n_v), int(n_w)
        self.t = np.arange(1, round(horizon / rollout_dt) + 1, dtype=np.float64) * rollout_dt
        self.normalisation = normalisation
        self.smoothing = smoothing
        self.c_max = c_max
        self.angular_admissibility = angular_admissibility
        self.prefer_collision_free = prefer_collision_free
        if not (clearance_floor >= 0 and math.isfinite(clearance_floor)):
            raise ConfigError(f"clearance_floor must be a finite value >= 0, got {clearance_floor}")
        self.clearance_floor = float(clearance_floor)
        self.reaction = reaction
        self.stall_time = stall_time
        if turn_done <= 0 or turn_check <= 0:
            raise ConfigError(
                f"turn_done and turn_check must be > 0, got {turn_done}, {turn_check}"
            )
        self.turn_done, self.turn_check = float(turn_done), float(turn_check)
        if not 0.0 <= yield_probability <= 1.0:
            raise ConfigError(f"yield_probability must be in [0, 1], got {yield_probability}")
        self.yield_probability = float(yield_probability)
        self.force_after = int(force_after)
        self.inflation, self.n_circles = inflation, n_circles
        self.dynamic_inflation = dynamic_inflation
        self.inflation_rate, self.predict_dynamic = inflation_rate, predict_dynamic
        self.dynamic_ttc = dynamic_ttc
        self.dynamic_brake = dynamic_brake
        self.dynamic_brake_corridor, self.dynamic_brake_buffer = (
            dynamic_brake_corridor,
            dynamic_brake_buffer,
        )
        self.backend, self.hard_speed_cap = backend, hard_speed_cap
        self.scoring = scoring
        self.min_span = dict(MIN_SPAN if min_span is None else min_span)
        self.evaluator: RolloutEvaluator | None = None
        self._body: RolloutEvaluator | None = None
        self.heading_margin = heading_margin
        self.lookahead = lookahead
        self.heading_carrot = heading_carrot
        self.field_resolution = field_resolution
        self.weight_adapter = weight_adapter
        self.limits = DriveLimits()
        self.dt = 0.1
        self.footprint = Footprint(inflation=inflation, n_circles=n_circles)
        self.field: Any = None
        self.goal_tolerance = 0.3
        self._stall = 0.0
        self.escape = StallEscape(
            stall_time=self.stall_time,
            turn_done=self.turn_done,
            force_after=self.force_after,
            yield_probability=self.yield_probability,
        )
        self.last: Decision | None = None

    def reset(self, context: EpisodeContext, *, rng: np.random.Generator | None = None) -> None:
        """Takes the robot model and the floor plan of a new episode (field built once).

        ``rng`` is the stall escape's random stream (who yields in a standoff); the navigation
        policy derives it from the episode seed and the agent (default: seed 0).
        """
        self.limits = context.robot.limits
        self.dt = float(context.dt)
        self.goal_tolerance = float(context.goal_tolerance)
        self.footprint = Footprint(
            context.robot.length, context.robot.width, self.inflation, self.n_circles
        )
        self.field = static_distance_field(
            context.layout.grid, self.field_resolution, signed=True
        )  # signed: a footprint probe inside a shelf measures its depth (the "deeper" rule)
        self.evaluator = self._body = None  # rebuilt for this footprint and floor plan
        self._stall = 0.0
        self.escape.reset(np.random.default_rng(0) if rng is None else rng)
        self.last = None
        if self.weight_adapter is not None:
            self.weight_adapter.reset(context)

    # ------------------------------------------------------------------ eqs 14, 16
    def window(self, v_c: float, w_c: float) -> tuple[float, float, float, float]:
        """U_S ∩ U_d (eqs 14, 16) as (v_lo, v_hi, w_lo, w_hi)."""
        lim, dt = self.limits, self.dt
        # clipping both ends into U_S keeps v_lo <= v_hi even when the measured speed is
        # slightly outside the limits.
        v_hi = min(max(v_c + lim.a_lin * dt, lim.v_min), lim.v_max)
        v_lo = min(max(v_c - lim.a_brake * dt, lim.v_min), lim.v_max)
        w_hi = min(max(w_c + lim.alpha * dt, -lim.w_max), lim.w_max)
        w_lo = min(max(w_c - lim.alpha * dt, -lim.w_max), lim.w_max)
        return v_lo, v_hi, w_lo, w_hi

    def sample(self, v_c: float, w_c: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The n_v × n_ω candidate grid, flattened row-major (u major).

        ``scoring="kernel"``: :func:`~baselines.local_controllers.kernels.grid_kernel`, the same
        values as the numpy code below.
        """
        v_lo, v_hi, w_lo, w_hi = self.window(v_c, w_c)
        if self.scoring == "kernel":
            return kernels.grid_kernel(v_lo, v_hi, w_lo, w_hi, self.n_v, self.n_w, float(w_c))
        vs = np.linspace(v_lo, v_hi, self.n_v) if self.n_v > 1 else np.array([v_hi])
        ws = np.linspace(w_lo, w_hi, self.n_w) if self.n_w > 1 else np.array([w_c])
        if self.n_w > 1 and w_lo < 0.0 < w_hi:  # keep an exactly straight candidate
            ws[np.argmin(np.abs(ws))] = 0.0
        return np.repeat(vs, ws.size), np.tile(ws, vs.size)

    def evaluate(
        self, pose: Sequence[float], v: NDArray[np.float64], w: NDArray[np.float64], scan: Scan
    ) -> Rollouts:
        """Rolls out candidates and computes their clearance, t_hit and d_free (eq 15)."""
        vel = scan.dynamic_velocities if self.predict_dynamic else None
        return self._evaluator()(pose, v, w, scan.dynamic_points, vel)

    def _evaluator(self) -> RolloutEvaluator:
        """The rollout evaluator of the current floor plan (built on first use)."""
        if self.field is None:
            raise RuntimeError("call reset(context) before using the controller")
        if self.evaluator is None or self.evaluator.field is not self.field:
            self.evaluator = RolloutEvaluator(
                self.footprint, self.field, self.t, dynamic_inflation=self.dynamic_inflation,
                inflation_rate=self.inflation_rate, backend=self.backend,
            )  # fmt: skip
        return self.evaluator

    def _body_evaluator(self) -> RolloutEvaluator:
        """A rollout evaluator of the body itself (footprint without inflation, floor plan)."""
        fp = self.footprint
        if self._body is None or self._body.field is not self.field:
            body = Footprint(fp.length, fp.width, 0.0, fp.n_circles)
            self._body = RolloutEvaluator(body, self.field, self.t, backend=self.backend)
        return self._body

    def _static(
        self, pose: Sequence[float], v: NDArray[np.float64], w: NDArray[np.float64]
    ) -> Rollouts:
        """Rollouts against the floor plan alone (no dynamic points)."""
        return self._evaluator()(pose, v, w, np.zeros((0, 2)))

    def admissible(self, r: Rollouts) -> NDArray[np.bool_]:
        """U_a (eq 15 corrected, with one control period of reaction).

        u ≤ √(2·a_brake·d_free) lets a slow candidate creep into an obstacle: at 0.1 m/s a contact
        0.01 m ahead still passes. The next decision (and so the first braking command) comes one
        control period later, so the check is u·Δt + u²/(2·a_brake) ≤ d_free, i.e.
        u ≤ √(2·a_brake·(d_free − u·Δt)); optionally the same for the rotation,
        |ω|·Δt + ω²/(2·α) ≤ φ_free (|ω| ≤ √(2·α·φ_free) without the reaction period). d_free and
        φ_free = |ω|·t_free run to the last rollout sample before the contact
        (:class:`~baselines.local_controllers.rollouts.RolloutEvaluator`).
        """
        u, w = np.abs(r.v), np.abs(r.w)
        reaction = self.dt if self.reaction else 0.0
        reach = u * reaction + u * u / (2.0 * self.limits.a_brake)
        ok = (reach <= r.d_free + 1e-9) | ~np.isfinite(r.d_free)
        if self.angular_admissibility:
            t_free = last_free_time(r.t_hit, r.t)
            hit = np.isfinite(t_free)
            phi_free = w * np.where(hit, t_free, 0.0)
            turn = w * reaction + w * w / (2.0 * self.limits.alpha)
            ok &= (turn <= phi_free + 1e-9) | ~hit
        return ok

    def safe(
        self, pose: Sequence[float], v: NDArray[np.float64], w: NDArray[np.float64], scan: Scan
    ) -> NDArray[np.bool_]:
        """Which of the commands (v, ω) pass eq (15) and the ``dynamic_ttc`` rule (if set).

        The tests of U_a without the critics, for a command that another controller chose
        (:class:`~baselines.local_controllers.shield.CommandShield`).
        """
        r = self.evaluate(pose, v, w, scan)
        ok = self.admissible(r)
        if self.dynamic_ttc is not None and r.t_hit_dynamic is not None:
            ok &= self._dynamic_safe(pose, r, scan)
        return np.asarray(ok, dtype=bool)

    def _stop_sample(self, r: Rollouts) -> NDArray[np.int64]:
        """Per candidate, the first rollout sample at or past its braking stop (eq 15 reach)."""
        u = np.abs(r.v)
        stop = u * self.dt + u * u / (2.0 * self.limits.a_brake)  # arc length to the stop
        k = (r.t[None, :] * u[:, None] < stop[:, None] - 1e-9).sum(axis=1)
        return np.minimum(k, r.t.size - 1)

    def _turn_room(self) -> float:
        """The centre's distance from the floor plan at which the body can turn in place, m.

        The half diagonal of the footprint (the corners' sweep) + ``CONTACT_GUARD`` + 0.02 m.
        """
        fp = self.footprint
        return math.hypot(0.5 * fp.length, 0.5 * fp.width) + CONTACT_GUARD + 0.02

    def _keeps_turn_room(
        self,
        pose: Sequence[float],
        r: Rollouts,
        k: NDArray[np.int64],
        need: NDArray[np.bool_] | None = None,
    ) -> NDArray[np.bool_]:
        """Candidates that stop (after eq 15's reaction and braking) where the body can turn.

        A 0.7 x 0.5 m box turning in place sweeps its corners out to its half diagonal; a robot
        whose centre comes closer than that to a shelf cannot turn without touching and, with
        v_min = 0, cannot back out either (a front against a shelf kink). The candidate's braking
        stop (the first rollout sample at or past it) must keep the centre at least
        min(half diagonal + ``CONTACT_GUARD`` + 0.02 m, its distance now) from the floor plan;
        passing closer on the way (a corner) is left to the clearance checks.

        A stop that is not roomy still passes when the robot could drive on from it: the
        inflated footprint stays clear along a straight drive of ``ADVANCE`` m from the stop
        pose. A robot running along a shelf face closer than the half diagonal (rounding a shelf
        corner into an aisle, or passing a gap beside its edge) is not trapped, and without this
        every moving candidate lost room: only the turns in place passed, which cannot give it
        back, and the robot stood facing the aisle. A front towards a kink fails both tests.

        ``need``: only these candidates matter to the caller (the others may come out False).
        With ``scoring="kernel"`` and the numba backend,
        :func:`~baselines.local_controllers.kernels.turn_room_kernel` evaluates just those, with
        the arithmetic of the numpy code below (the reference).
        """
        fp = self.footprint
        room = self._turn_room()
        now = float(field_at(self.field, np.array(pose[0]), np.array(pose[1])))
        rows = np.arange(len(r))
        xs, ys, th = r.x[rows, k], r.y[rows, k], r.theta[rows, k]
        if self.scoring == "kernel" and self.backend == "numba":
            need = np.ones(len(r), dtype=bool) if need is None else need
            return self._evaluator().turn_room(
                xs, ys, th, need, now, room, np.linspace(0.1, ADVANCE, 6)
            )
        keeps = field_at(self.field, xs, ys) >= min(room, now) - 1e-3
        tight = ~keeps
        if tight.any():
            s = np.linspace(0.1, ADVANCE, 6)
            c, sn = np.cos(th[tight])[:, None], np.sin(th[tight])[:, None]
            ahead = footprint_clearance(
                xs[tight][:, None] + s * c, ys[tight][:, None] + s * sn,
                np.repeat(th[tight][:, None], s.size, axis=1), fp, self.field, np.zeros((0, 2)),
            )  # fmt: skip
            keeps[tight] = ahead.min(axis=1) >= 0.0
        return keeps

    def brake_speed(self, pose: Sequence[float], scan: Scan) -> float:
        """Highest speed that still stops short of the dynamic obstacles ahead (``dynamic_brake``).

        Points in the corridor ahead (|lateral| ≤ W/2 + ``dynamic_brake_corridor``, along the
        heading) at a gap d from the inflated front edge give √(2·a_brake·(d − buffer)), halved
        distance when the point's tracked velocity closes in faster than 0.2 m/s.
        """
        pts = scan.dynamic_points
        if not len(pts):
            return math.inf
        c, s = math.cos(pose[2]), math.sin(pose[2])
        rel = pts - np.asarray(pose[:2], dtype=np.float64)
        along = rel[:, 0] * c + rel[:, 1] * s
        lateral = np.abs(rel[:, 1] * c - rel[:, 0] * s)
        fp = self.footprint
        inside = (along > 0) & (lateral <= fp.half_width + self.dynamic_brake_corridor)
        if not inside.any():
            return math.inf
        gap = along[inside] - fp.half_length - self.dynamic_brake_buffer
        if scan.dynamic_velocities is not None:
            vel = scan.dynamic_velocities[inside]
            closing = (vel[:, 0] * c + vel[:, 1] * s) < -0.2
            gap = np.where(closing, 0.5 * gap, gap)
        d = max(float(gap.min()), 0.0)
        return math.sqrt(2.0 * self.limits.a_brake * d)

    # ------------------------------------------------------------------ decision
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
        """One DWA decision (eqs 14-18).

        Args:
            pose: robot pose (x, y, theta), world.
            velocity: measured (u_c, ω_c).
            target: heading target (look-ahead point), world.
            scan: the processed lidar scan.
            goal: the final goal when ``target`` is the goal itself (the robot slows down).
            path: local global-path points (heading carrot, optional path critic).
            speed_cap: speed the velocity term rewards at most (goal and corners ahead), m/s.

        Returns:
            The :class:`Decision`, with the predicted clearance of the chosen command.
        """
        d = self._decide(pose, velocity, target, scan, goal, path, speed_cap)
        if d.predicted_clearance is None:  # a recovery command: roll it out for the record
            vel = scan.dynamic_velocities if self.predict_dynamic else None
            r = self._evaluator()(pose, np.array([d.v]), np.array([d.w]), scan.dynamic_points, vel)
            d.predicted_clearance = float(r.min_clearance[0])
        self.last = d
        return d

    def _decide(
        self,
        pose: Sequence[float],
        velocity: Sequence[float],
        target: Sequence[float],
        scan: Scan,
        goal: Sequence[float] | None,
        path: NDArray[np.float64] | None,
        speed_cap: float | None,
    ) -> Decision:
        """The decision of :meth:`compute` (recovery decisions without a predicted clearance)."""
        v_c, w_c = float(velocity[0]), float(velocity[1])
        if self.dynamic_brake:
            brake = self.brake_speed(pose, scan)
            speed_cap = brake if speed_cap is None else min(float(speed_cap), brake)
        v, w = self.sample(v_c, w_c)
        r, scores, ok = self._candidates(pose, v, w, scan, target, goal, path, speed_cap)
        if self.dynamic_ttc is not None and r.t_hit_dynamic is not None:
            ok &= self._dynamic_safe(pose, r, scan)
        if self.prefer_collision_free:
            free = ok & ~np.isfinite(r.t_hit)
            if free.any():
                ok = free
        if self.clearance_floor > 0 and r.start_clearance is not None:
            floor = min(self.clearance_floor, r.start_clearance)
            # turns in place are left to eq 15's angular condition: turning a 0.7 x 0.5 m box in
            # a 2 m aisle sweeps its inflated corners to the shelf faces
            roomy = ok & ((r.min_clearance >= floor - 1e-9) | (np.abs(r.v) < 0.02))
            roomy &= self._keeps_turn_room(pose, r, self._stop_sample(r), roomy)
            if roomy.any():
                ok = roomy
        if self.hard_speed_cap and speed_cap is not None:  # a limit, not only a soft term
            capped = ok & (v <= max(float(speed_cap), float(v.min())) + 1e-9)
            if capped.any():
                ok = capped
        weights = dict(self.weights)
        if self.weight_adapter is not None:
            adapted, extra = self.weight_adapter.update(
                scan=scan, rollouts=r, admissible=ok.copy(), scores=scores, weights=weights
            )
            weights = adapted
            if extra is not None and (ok & extra).any():
                ok &= extra
        n_ok = int(ok.sum())
        if n_ok == 0:
            return self._recover(pose, v_c, w_c, target, r, weights, scan)
        best, norm = self._choose(scores, ok, weights)
        vb, wb = float(v[best]), float(w[best])
        # stalled: not moving although not at rest by choice (pushing, or choosing to stand)
        stopped = abs(v_c) < 0.05 and abs(w_c) < 0.1 and (vb < 0.02 or abs(v_c) < 0.5 * vb)
        self._stall = self._stall + self.dt if stopped else 0.0
        if self._stall > self.stall_time or self.escape.mode is not None:
            escape = self._escape(pose, w_c, target, r, weights, n_ok, scan)
            if escape is not None:
                return escape
        traj = np.vstack([[r.start[0], r.start[1]], np.stack([r.x[best], r.y[best]], axis=1)])
        breakdown = {k: (float(scores[k][best]), float(norm[k][best])) for k in scores}
        clear = float(r.min_clearance[best])
        self.last = Decision(vb, wb, traj, len(r), n_ok, weights, breakdown, None, clear)
        return self.last

    def _candidates(
        self,
        pose: Sequence[float],
        v: NDArray[np.float64],
        w: NDArray[np.float64],
        scan: Scan,
        target: Sequence[float],
        goal: Sequence[float] | None,
        path: NDArray[np.float64] | None,
        speed_cap: float | None,
    ) -> tuple[Rollouts, dict[str, NDArray[np.float64]], NDArray[np.bool_]]:
        """The rollouts, the critic scores and U_a (eq 15, finite scores) of the candidates.

        With ``scoring="kernel"`` (and the numba backend, the heading, clearance and velocity
        critics, no heading carrot in use) one kernel call
        (:meth:`RolloutEvaluator.candidates`); otherwise, and as the reference that the kernel
        equals bit for bit, :meth:`evaluate`, the critics and :meth:`admissible`.
        """
        carrot = self.heading_carrot and path is not None and len(path) >= 2
        kernel = self.scoring == "kernel" and self.backend == "numba"
        if kernel and not carrot and set(self.critics) <= _KERNEL_CRITICS:
            vel = scan.dynamic_velocities if self.predict_dynamic else None
            terms = CandidateTerms(
                (float(target[0]), float(target[1])), self.heading_margin, self.c_max, speed_cap,
                self.dt if self.reaction else 0.0, self.limits.a_brake, self.limits.alpha,
                self.angular_admissibility,
            )  # fmt: skip
            r, by_name, ok = self._evaluator().candidates(
                pose, v, w, scan.dynamic_points, vel, terms
            )
            return r, {k: by_name[k] for k in self.critics}, ok
        r = self.evaluate(pose, v, w, scan)
        ctx = CriticContext(
            np.asarray(target, dtype=np.float64),
            self.limits,
            self.c_max,
            None if goal is None else np.asarray(goal, dtype=np.float64),
            self.goal_tolerance,
            path,
            self.heading_margin,
            self.lookahead,
            speed_cap,
            self.heading_carrot,
        )
        scores = {name: c.score(r, ctx) for name, c in self.critics.items()}
        ok = self.admissible(r)
        for s in scores.values():
            ok &= np.isfinite(s)
        return r, scores, ok

    def _choose(
        self,
        scores: Mapping[str, NDArray[np.float64]],
        ok: NDArray[np.bool_],
        weights: Mapping[str, float],
    ) -> tuple[int, dict[str, NDArray[np.float64]]]:
        """The best admissible candidate (U not empty) and the normalised terms (eq 18).

        ``scoring="kernel"`` with min-max normalisation and no smoothing:
        :func:`~baselines.local_controllers.kernels.choose_kernel`, bit-identical to the
        reference below (:func:`normalise`, the weighted sum, :func:`smooth`, the argmax).
        """
        if self.scoring == "kernel" and self.normalisation == "minmax" and not self.smoothing:
            names = list(scores)
            best, norm2 = kernels.choose_kernel(
                np.stack([scores[k] for k in names]), ok,
                np.array([weights.get(k, 0.0) for k in names], dtype=np.float64),
                np.array([self.min_span.get(k, 0.0) for k in names], dtype=np.float64),
            )  # fmt: skip
            return int(best), dict(zip(names, norm2, strict=True))
        norm = {
            k: normalise(s, ok, self.normalisation, self.min_span.get(k, 0.0))
            for k, s in scores.items()
        }
        g = sum(weights.get(k, 0.0) * norm[k] for k in norm)
        g = np.asarray(g, dtype=np.float64)
        if self.smoothing:
            g = smooth(g, ok, self.n_v, self.n_w)
        g = np.where(ok, g, -np.inf)
        return int(np.argmax(g)), norm

    def _recover(
        self,
        pose: Sequence[float],
        v_c: float,
        w_c: float,
        target: Sequence[float],
        r: Rollouts,
        weights: dict[str, float],
        scan: Scan | None = None,
    ) -> Decision:
        """U = ∅ (eq 17): brake at a_brake along the current arc; rotate in place after a stall.

        Braking keeps the curvature ω/u of the current motion (ω scales with u), because eq (15)
        guarantees a stop within d_free only along the arc; ω = 0 would leave the arc that was
        checked.
        """
        self._stall += self.dt
        if self._stall > self.stall_time:
            escape = self._escape(pose, w_c, target, r, weights, 0, scan)
            if escape is not None:
                return escape
        vb = max(self.limits.v_min, v_c - self.limits.a_brake * self.dt)
        wb = w_c * vb / v_c if v_c > 0.05 else 0.0
        wb = min(max(wb, w_c - self.limits.alpha * self.dt), w_c + self.limits.alpha * self.dt)
        self.last = Decision(vb, wb, self._arc(pose, vb, wb), len(r), 0, weights, {}, "brake")
        return self.last

    def _escape(
        self,
        pose: Sequence[float],
        w_c: float,
        target: Sequence[float],
        r: Rollouts,
        weights: dict[str, float],
        n_ok: int,
        scan: Scan | None,
    ) -> Decision | None:
        """One step of the stall escape (:class:`~.escape.StallEscape`); None when it is over."""
        return self.escape.step(self, pose, w_c, target, r, weights, n_ok, scan)

    def end_stall(self) -> None:
        """Clears the stall timer (the escape is over)."""
        self._stall = 0.0

    def clear_heading(self, pose: Sequence[float], bearing: float) -> float | None:
        """The heading nearest ``bearing`` from which the robot can drive straight out.

        Headings every 0.1 rad on both sides of ``bearing`` (nearest first, at most π away) are
        tried; one qualifies when the turn in place to it keeps the body clear of the floor plan
        over the whole sweep (no closer than ``SWEEP_GUARD``, or than now when already closer)
        and a straight drive of ``ADVANCE`` m at 0.3 m/s from it is free of contact and
        admissible (eq 15) for the inflated footprint. A heading whose drive ends where the body
        can turn in place (the centre at least the half diagonal plus ``CONTACT_GUARD`` + 0.02 m
        from the floor plan, the turn room of :meth:`_keeps_turn_room`) is preferred to one
        whose drive ends as tight as it began: a robot beside a shelf face that cannot turn
        towards its target must first get away from the face, and a drive along it only moves
        the trap. None: no qualifying heading.

        The sweep of each turn is read in one kernel call that stops at the first heading
        too close (:meth:`RolloutEvaluator.sweep_blocked`); :meth:`_clear_heading_reference`,
        one evaluator call per sweep heading, gives the same heading bit for bit.
        """
        body = self._body_evaluator()
        return self._heading_search(
            pose, bearing, lambda sweep, need: body.sweep_blocked(pose[0], pose[1], sweep, need)
        )

    def _clear_heading_reference(self, pose: Sequence[float], bearing: float) -> float | None:
        """The reference of :meth:`clear_heading`: one evaluator call per sweep heading.

        :meth:`clear_heading` as first written: the body's clearance over each alignment turn
        read at every sweep heading, then ``min``; the search returns the same heading bit for
        bit (tests/test_dwa_kernels.py).
        """
        return self._heading_search(
            pose,
            bearing,
            lambda sweep, need: (
                min(self._body_clearance((pose[0], pose[1], h)) for h in sweep) <= need
            ),
        )

    def _heading_search(
        self,
        pose: Sequence[float],
        bearing: float,
        blocked: Callable[[NDArray[np.float64], float], bool],
    ) -> float | None:
        """The search of :meth:`clear_heading`; ``blocked(sweep, need)`` checks a turn's sweep."""
        need = min(SWEEP_GUARD, self._body_clearance(pose) - 1e-3)
        theta = float(pose[2])
        gap = math.remainder(bearing - theta, 2 * math.pi)
        turns = {
            round(math.remainder(gap + side * o, 2 * math.pi), 3)
            for o in np.arange(0.0, math.pi + 1e-9, 0.1)
            for side in (1.0, -1.0)
        }
        # nearest the bearing first, then the smaller turn
        order = sorted(turns, key=lambda d: (abs(math.remainder(d - gap, 2 * math.pi)), abs(d)))
        u = np.array([0.3])
        k_out = min(round(ADVANCE / 0.3 / self.dt), self.t.size - 1)
        t_out = self.t[k_out]
        room = self._turn_room()
        tight: float | None = None  # the first qualifying heading whose drive ends tight
        for d in order:
            sweep = theta + np.linspace(0.0, d, max(2, int(abs(d) / 0.05) + 1))[1:]
            if blocked(sweep, need):
                continue
            drive = self._static((pose[0], pose[1], theta + d), u, np.zeros(1))
            if drive.t_hit[0] > t_out and bool(self.admissible(drive)[0]):
                end = field_at(self.field, drive.x[:, k_out], drive.y[:, k_out])
                if float(end[0]) >= room:
                    return theta + d
                tight = theta + d if tight is None else tight
        return tight

    def _body_clearance(self, pose: Sequence[float]) -> float:
        """Clearance of the un-inflated footprint at ``pose`` from the floor plan, m."""
        r = self._body_evaluator()(pose, np.zeros(1), np.zeros(1), np.zeros((0, 2)))
        assert r.start_clearance is not None, "the evaluator gives the start clearance"
        return float(r.start_clearance)

    def advance_command(
        self, pose: Sequence[float], u: float, scan: Scan | None
    ) -> tuple[float, float]:
        """The escape's drive out of a tight spot: (u, ω), one acceleration step above ``u``.

        Candidates: speeds up to min(u + a_lin·Δt, 0.3 m/s) on the straight line and on arcs of
        ω ∈ {±``ADVANCE_TURN``, ±``ADVANCE_TURN``/2} (within one step of angular acceleration),
        free of contact over the horizon against the floor plan (and, with a scan and
        ``dynamic_ttc``, the dynamic obstacles) and admissible (eq 15). The chosen one ends its
        rollout with the most turn room (:meth:`_turn_room`, counted up to that radius), then
        is the fastest, then the straightest: along a shelf face that leaves no room to turn,
        an arc away from it is what frees the robot; where the straight drive ends with room,
        it is the straight drive. (0, 0): none moves.
        """
        top = min(u + self.limits.a_lin * self.dt, 0.3)
        speeds = np.linspace(0.0, top, 7)[1:]
        turns = np.array([0.0, -0.5, 0.5, -1.0, 1.0]) * ADVANCE_TURN
        v, w = (a.ravel() for a in np.meshgrid(speeds, turns, indexing="ij"))
        r = self._static(pose, v, w)
        ok = self.admissible(r) & ~np.isfinite(r.t_hit)
        if scan is not None and len(scan.dynamic_points):
            dyn = self.evaluate(pose, v, w, scan)
            ok &= self.admissible(dyn)
            if self.dynamic_ttc is not None:
                ok &= self._dynamic_safe(pose, dyn, scan)
        if not ok.any():
            return 0.0, 0.0
        room = np.minimum(field_at(self.field, r.x[:, -1], r.y[:, -1]), self._turn_room())
        best = min(np.flatnonzero(ok), key=lambda i: (-round(float(room[i]), 3), -v[i], abs(w[i])))
        return float(v[best]), float(w[best])

    def in_place(
        self,
        pose: Sequence[float],
        w: float,
        r: Rollouts,
        n_ok: int,
        weights: dict[str, float],
        recovery: str,
    ) -> Decision:
        """A recovery decision that turns in place at ``w`` (0: stand)."""
        self.last = Decision(0.0, w, self._arc(pose, 0.0, w), len(r), n_ok, weights, {}, recovery)
        return self.last

    @staticmethod
    def dynamic_near(pose: Sequence[float], scan: Scan | None, radius: float = 2.0) -> bool:
        """Whether a dynamic point lies within ``radius`` of the robot."""
        if scan is None or not len(scan.dynamic_points):
            return False
        d = scan.dynamic_points - np.asarray(pose[:2], dtype=np.float64)
        return bool((np.einsum("ij,ij->i", d, d) < radius * radius).any())

    def turn_clear(
        self,
        pose: Sequence[float],
        spins: NDArray[np.float64],
        scan: Scan | None,
        *,
        body: bool = False,
        span: float | None = None,
    ) -> NDArray[np.bool_]:
        """Which turns in place (v = 0, ω = ``spins``) are clear over the next ``turn_check``.

        The check covers ``turn_check`` radians (``span`` when given: the turn that is left to
        a known heading) plus the turn that stopping takes (one control period of reaction and
        |ω|²/(2·α)): the whole sweep of the manoeuvre, against the floor plan and (with
        ``scan`` and ``dynamic_ttc``) the dynamic points. ``body``: against the floor plan only
        the body itself counts (the un-inflated footprint must stay ``CONTACT_GUARD`` clear, or
        get no closer than now when it is not), the last resort of a robot that cannot turn
        within its margin.
        """
        rate = max(float(np.abs(spins).max()), 1e-6)
        stop = rate * self.dt + rate * rate / (2.0 * self.limits.alpha)
        angle = self.turn_check if span is None else span
        horizon = min(float(self.t[-1]), (angle + stop) / rate)
        if body:  # the un-inflated footprint, CONTACT_GUARD short of touching (or no deeper)
            alone = self._body_evaluator()(pose, np.zeros(spins.size), spins, np.zeros((0, 2)))
            c0 = float(alone.start_clearance)  # type: ignore[arg-type]
            worst = alone.clearance[:, self.t <= horizon + 1e-9].min(axis=1)
            clear = worst > min(CONTACT_GUARD, c0 - 1e-3)
        else:
            alone = self._static(pose, np.zeros(spins.size), spins)
            clear = ~(alone.t_hit <= horizon)
        if self.dynamic_ttc is not None and scan is not None and len(scan.dynamic_points):
            spin = self.evaluate(pose, np.zeros(spins.size), spins, scan)
            assert spin.t_hit_dynamic is not None, "a scan with dynamic points gives t_hit_dynamic"
            clear &= ~(spin.t_hit_dynamic < min(self.dynamic_ttc, horizon))
        return clear

    def _dynamic_safe(self, pose: Sequence[float], r: Rollouts, scan: Scan) -> NDArray[np.bool_]:
        """The ``dynamic_ttc`` rule: no candidate reaches a dynamic obstacle's margin sooner.

        When no candidate passes, standing still itself closes in (a robot right behind, a
        person walking up, or the margin growing around an obstacle already within it); then
        the candidates that touch later than standing still (or never) and whose dynamic clearance
        never falls below its pass, so that the robot may move away instead of waiting to be
        touched (driving at an oncoming robot stays excluded).
        """
        assert self.dynamic_ttc is not None and r.t_hit_dynamic is not None
        safe = np.asarray(~(r.t_hit_dynamic < self.dynamic_ttc), dtype=bool)
        if safe.any() or r.min_dynamic_clearance is None or not len(scan.dynamic_points):
            return safe
        stand = self.evaluate(pose, np.zeros(1), np.zeros(1), scan)
        assert stand.t_hit_dynamic is not None and stand.min_dynamic_clearance is not None
        t_stand = float(stand.t_hit_dynamic[0])
        later = (r.t_hit_dynamic > t_stand) | ~np.isfinite(r.t_hit_dynamic)
        return later & (r.min_dynamic_clearance >= float(stand.min_dynamic_clearance[0]) - 1e-3)

    def yield_set(self, pose: Sequence[float], r: Rollouts, scan: Scan | None) -> NDArray[np.bool_]:
        """Candidates a yielding robot may take.

        Admissible against the floor plan (eq 15) and never closer to the dynamic obstacles than
        standing still would be. The usual ``dynamic_ttc`` rule would forbid every motion of a
        robot boxed in by others; moving away from them is what ends the standoff.
        """
        alone = self._static(pose, r.v, r.w)
        ok = self.admissible(alone) & ~np.isfinite(alone.t_hit)
        if r.min_dynamic_clearance is not None and scan is not None and len(scan.dynamic_points):
            stand = self.evaluate(pose, np.zeros(1), np.zeros(1), scan).min_dynamic_clearance
            assert stand is not None, "a scan with dynamic points gives dynamic clearances"
            ok &= r.min_dynamic_clearance >= float(stand[0]) - 0.01
        return ok

    def most_room(self, r: Rollouts, ok: NDArray[np.bool_], scan: Scan | None) -> int:
        """The admissible candidate with the most room half a metre ahead of its end pose.

        Room is the distance of that point to the floor plan (static distance field) and to
        the nearest dynamic point: turning away from a robot in front raises it, driving away
        raises it further.
        """
        th = r.theta[:, -1]
        ex, ey = r.x[:, -1] + 0.5 * np.cos(th), r.y[:, -1] + 0.5 * np.sin(th)
        room = np.asarray(self.field.query(ex, ey), dtype=np.float64)
        if scan is not None and len(scan.dynamic_points):
            pts = scan.dynamic_points
            d = np.hypot(ex[:, None] - pts[None, :, 0], ey[:, None] - pts[None, :, 1]).min(axis=1)
            room = np.minimum(room, d)
        return int(np.argmax(np.where(ok, room, -np.inf)))

    def _arc(self, pose: Sequence[float], v: float, w: float) -> NDArray[np.float64]:
        x, y, _ = rollout(pose, np.array([v]), np.array([w]), self.t)
        return np.vstack([[pose[0], pose[1]], np.stack([x[0], y[0]], axis=1)])
