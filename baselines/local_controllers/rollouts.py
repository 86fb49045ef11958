"""Candidate rollouts of the DWA: exact arcs, footprint clearance, t_hit and d_free (eq 15).

Two interchangeable backends compute the same
:class:`~baselines.local_controllers.critics.Rollouts`:

- ``"numpy"``: the readable reference, :func:`rollout` (one broadcast
  :func:`acodwa_env.kinematics.unicycle_step` call) with
  :func:`~baselines.local_controllers.critics.footprint_clearance`;
- ``"numba"`` (default): :func:`~baselines.local_controllers.kernels.rollout_clearance`, the same
  loops compiled, about 10-20x less CPU per decision.

Dynamic points may carry velocities (the obstacle tracker's estimates): they are predicted to
p + vel·t at each rollout sample, with a margin ``inflation + inflation_rate·t``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acodwa_env.geometry import wrap_angles
from acodwa_env.grid import DistanceField
from acodwa_env.kinematics import unicycle_step
from baselines.local_controllers import kernels
from baselines.local_controllers.critics import (
    Footprint,
    Rollouts,
    dynamic_clearance,
    footprint_clearance,
)

BACKENDS = ("numba", "numpy")
#: a robot inside its margin may go no deeper than this short of the body itself, m
CONTACT_GUARD = 0.005


def rollout(
    pose: Sequence[float], v: NDArray[np.float64], w: NDArray[np.float64], t: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Poses of constant-(v, ω) candidates at times ``t`` (exact arcs, one broadcast call).

    Args:
        pose: start (x, y, theta).
        v: (n,) linear velocities.
        w: (n,) angular velocities.
        t: (T,) times after the start, s.

    Returns:
        x, y, theta arrays of shape (n, T).
    """
    return unicycle_step(pose[0], pose[1], pose[2], v[:, None], w[:, None], t[None, :])


def last_free_time(t_hit: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Time of the last rollout sample before each contact (0 before the first; inf if none).

    The contact lies somewhere between that sample and the hit sample ``t_hit``: measuring the
    free distance of eq (15) to the hit sample would overestimate it by up to u·Δt_sample
    (0.2 m at 2 m/s with 0.1 s samples).
    """
    prev = np.concatenate([[0.0], t[:-1]])
    hit = np.isfinite(t_hit)
    return np.where(hit, np.interp(np.where(hit, t_hit, 0.0), t, prev), np.inf)


@dataclass(frozen=True)
class CandidateTerms:
    """What :meth:`RolloutEvaluator.candidates` needs besides the rollouts.

    Attributes:
        target: heading target (x, y), world.
        heading_margin: see :class:`~baselines.local_controllers.critics.HeadingCritic`, m.
        c_max: clearance clip, m.
        speed_cap: speed the velocity term rewards at most, m/s, or None.
        reaction: the reaction time of eq (15) (the control period, or 0), s.
        a_brake: braking deceleration, m/s².
        alpha: angular acceleration limit, rad/s².
        angular: also test the rotation condition of eq (15).
    """

    target: tuple[float, float]
    heading_margin: float
    c_max: float
    speed_cap: float | None
    reaction: float
    a_brake: float
    alpha: float
    angular: bool


class RolloutEvaluator:
    """Rolls candidates out and measures their clearance against the map and dynamic points.

    Args:
        footprint: the inflated robot footprint.
        field: the static distance field of the floor plan.
        t: (T,) rollout sample times, s.
        dynamic_inflation: margin around dynamic points at t = 0, m.
        inflation_rate: growth of that margin per second of prediction, m/s.
        backend: ``"numba"`` or ``"numpy"``.
    """

    def __init__(
        self,
        footprint: Footprint,
        field: DistanceField,
        t: NDArray[np.float64],
        *,
        dynamic_inflation: float = 0.05,
        inflation_rate: float = 0.0,
        backend: str = "numba",
    ) -> None:
        self.footprint, self.field, self.t = footprint, field, np.asarray(t, dtype=np.float64)
        self.dynamic_inflation, self.inflation_rate = dynamic_inflation, inflation_rate
        self.backend = backend
        self._values = kernels.as_float_field(field.values)
        self._offsets = np.ascontiguousarray(footprint.offsets, dtype=np.float64)
        self._probes = np.ascontiguousarray(footprint.corners, dtype=np.float64)
        self._origin = (float(field.origin[0]), float(field.origin[1]))
        self._resolution = float(field.resolution)
        self._bound = kernels.edge_bound(self._probes, self._values, self._resolution)

    def __call__(
        self,
        pose: Sequence[float],
        v: NDArray[np.float64],
        w: NDArray[np.float64],
        points: NDArray[np.float64],
        velocities: NDArray[np.float64] | None = None,
    ) -> Rollouts:
        """The :class:`Rollouts` of candidates (v, w) from ``pose``.

        A candidate "hits" where its clearance is <= 0; when the robot is already in contact
        (pushed, or a worker walked into it) only going deeper than now counts, so that motions
        that free the robot stay admissible. A rollout ends at its first hit (where the robot
        would be against the obstacle; eq 15 keeps only candidates that stop before it): the
        clearance after it is inf, and its minimum covers the rollout up to that sample. The
        clearance to the dynamic points alone is still followed over the whole horizon (its
        own first contact ``t_hit_dynamic``, for the ``dynamic_ttc`` rule, may come later).
        """
        x0, y0, th0 = float(pose[0]), float(pose[1]), float(pose[2])
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        vel = (
            np.zeros_like(pts)
            if velocities is None
            else np.ascontiguousarray(velocities, dtype=np.float64).reshape(-1, 2)
        )
        fp = self.footprint
        if self.backend == "numba":
            x, y, th, clear, cdyn, c0, c0d = kernels.rollout_clearance(
                x0, y0, th0, np.ascontiguousarray(v, dtype=np.float64),
                np.ascontiguousarray(w, dtype=np.float64), self.t, self._offsets, fp.radius,
                self._probes, fp.half_length, fp.half_width, self._values,
                float(self.field.origin[0]), float(self.field.origin[1]),
                float(self.field.resolution), pts, vel, float(self.dynamic_inflation),
                float(self.inflation_rate), fp.inflation,
            )  # fmt: skip
        else:
            x, y, th = rollout((x0, y0, th0), v, w, self.t)
            kw: dict[str, Any] = {"velocities": vel, "inflation_rate": self.inflation_rate}
            clear = footprint_clearance(
                x, y, th, fp, self.field, pts, self.dynamic_inflation, times=self.t, **kw
            )
            c0 = float(
                footprint_clearance(
                    np.array([x0]), np.array([y0]), np.array([th0]), fp, self.field, pts,
                    self.dynamic_inflation, times=np.zeros(1), **kw,
                )[0]
            )  # fmt: skip
            cdyn = dynamic_clearance(x, y, th, fp, pts, self.dynamic_inflation, times=self.t, **kw)
            c0d = float(
                dynamic_clearance(
                    np.array([x0]), np.array([y0]), np.array([th0]), fp, pts,
                    self.dynamic_inflation, times=np.zeros(1), **kw,
                )[0]
            )  # fmt: skip
        t_hit = self._first_hit(clear, c0, fp.inflation)
        clear[self.t[None, :] > t_hit[:, None]] = np.inf  # the rollout ends at its first hit
        t_free = last_free_time(t_hit, self.t)
        d_free = np.where(np.isfinite(t_hit), np.abs(v) * np.where(np.isfinite(t_hit), t_free, 0.0),
                          np.inf)  # fmt: skip
        t_dyn = self._first_hit(cdyn, c0d, self.dynamic_inflation)
        return Rollouts(v, w, self.t, x, y, th, (x0, y0, th0), clear, clear.min(axis=1), t_hit,
                        d_free, t_dyn, cdyn.min(axis=1), float(c0))  # fmt: skip

    def candidates(
        self,
        pose: Sequence[float],
        v: NDArray[np.float64],
        w: NDArray[np.float64],
        points: NDArray[np.float64],
        velocities: NDArray[np.float64] | None,
        terms: CandidateTerms,
    ) -> tuple[Rollouts, dict[str, NDArray[np.float64]], NDArray[np.bool_]]:
        """:meth:`__call__`, the critics and eq (15) in one kernel call (numba backend only).

        Args:
            pose: start (x, y, theta).
            v: (n,) linear velocities.
            w: (n,) angular velocities.
            points: (p, 2) dynamic points.
            velocities: (p, 2) their velocities, or None.
            terms: what the critics and the admissibility test need.

        Returns:
            The :class:`Rollouts` (as :meth:`__call__`), the heading, clearance and velocity
            scores (as the critics without a heading carrot) and U_a of eq (15) with the
            finite-score test, each bit-identical to the numpy code they replace.
        """
        x0, y0, th0 = float(pose[0]), float(pose[1]), float(pose[2])
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        vel = (
            np.zeros_like(pts)
            if velocities is None
            else np.ascontiguousarray(velocities, dtype=np.float64).reshape(-1, 2)
        )
        fp = self.footprint
        reach = max(math.hypot(terms.target[0] - x0, terms.target[1] - y0) - terms.heading_margin,
                    0.0)  # fmt: skip
        cap = math.nan if terms.speed_cap is None else float(terms.speed_cap)
        (x, y, th, clear, c0, min_cl, t_hit, d_free, t_dyn, min_dyn, h_dy, h_dx, h_psi, s_clear,
         s_vel, ok) = kernels.candidate_kernel(
            x0, y0, th0, v, w, self.t, self._offsets, fp.radius, self._probes, fp.half_length,
            fp.half_width, self._values, self._origin[0], self._origin[1], self._resolution, pts,
            vel, float(self.dynamic_inflation), float(self.inflation_rate), *self._bound,
            fp.inflation,
            float(terms.target[0]), float(terms.target[1]), reach, terms.c_max, cap,
            terms.reaction, terms.a_brake, terms.alpha, terms.angular,
        )  # fmt: skip
        r = Rollouts(v, w, self.t, x, y, th, (x0, y0, th0), clear, min_cl, t_hit, d_free, t_dyn,
                     min_dyn, float(c0))  # fmt: skip
        heading = np.pi - np.abs(wrap_angles(np.arctan2(h_dy, h_dx) - h_psi))
        ok &= np.isfinite(heading)
        return r, {"heading": heading, "clearance": s_clear, "velocity": s_vel}, ok

    def turn_room(
        self,
        xs: NDArray[np.float64],
        ys: NDArray[np.float64],
        th: NDArray[np.float64],
        need: NDArray[np.bool_],
        now: float,
        room: float,
        distances: NDArray[np.float64],
    ) -> NDArray[np.bool_]:
        """:func:`~baselines.local_controllers.kernels.turn_room_kernel` on this footprint/field.

        Args:
            xs: (n,) stop-pose x of the candidates.
            ys: (n,) stop-pose y.
            th: (n,) stop-pose headings.
            need: (n,) the candidates to evaluate (the others come out False).
            now: the field at the robot, m.
            room: the turn room, m.
            distances: the straight-drive distances checked from a stop without room, m.

        Returns:
            (n,) whether each needed stop keeps the room or can drive on.
        """
        return kernels.turn_room_kernel(
            np.ascontiguousarray(xs, dtype=np.float64), np.ascontiguousarray(ys, dtype=np.float64),
            np.ascontiguousarray(th, dtype=np.float64), np.ascontiguousarray(need, dtype=np.bool_),
            float(now), float(room), np.ascontiguousarray(distances, dtype=np.float64),
            self._offsets, self.footprint.radius, self._probes, self._values, self._origin[0],
            self._origin[1], self._resolution,
        )  # fmt: skip

    def sweep_blocked(self, x: float, y: float, headings: NDArray[np.float64], need: float) -> bool:
        """Whether ``min(start clearance at (x, y, h) for h in headings) <= need``.

        The start clearance is that of :meth:`__call__` without dynamic points (the footprint
        against the floor plan at the pose); ``min`` is Python's (a NaN first clearance makes
        it NaN, later NaNs are ignored). The numba backend reads the poses in one call of
        :func:`~baselines.local_controllers.kernels.sweep_blocked_kernel`, stopping at the
        first clearance <= ``need``, bit-identical to one :meth:`__call__` per heading; the
        numpy backend makes those calls, stopping there too.

        Args:
            x: the position's x, world.
            y: the position's y, world.
            headings: (n,) headings, n >= 1, rad.
            need: the clearance threshold, m.

        Returns:
            True when the body comes within ``need`` at one of the headings (as ``min`` has it).
        """
        hs = np.ascontiguousarray(headings, dtype=np.float64)
        if hs.size == 0:
            raise ValueError("sweep_blocked() needs at least one heading")
        none = np.zeros((0, 2))
        if self.backend == "numba":
            fp = self.footprint
            hit = kernels.sweep_blocked_kernel(
                float(x), float(y), hs, float(need), self._offsets, fp.radius, self._probes,
                fp.half_length, fp.half_width, self._values, float(self.field.origin[0]),
                float(self.field.origin[1]), float(self.field.resolution), none,
                np.zeros_like(none), float(self.dynamic_inflation), float(self.inflation_rate),
            )  # fmt: skip
            return bool(hit)
        for i, h in enumerate(hs):
            c0 = self((x, y, float(h)), np.zeros(1), np.zeros(1), none).start_clearance
            assert c0 is not None, "the evaluator gives the start clearance"
            if c0 <= need:
                return True
            if i == 0 and math.isnan(c0):  # min() of a NaN first is NaN
                return False
        return False

    def _first_hit(
        self, clear: NDArray[np.float64], c0: float, margin: float
    ) -> NDArray[np.float64]:
        """First sample time where ``clear`` is a hit, inf if none.

        A hit is clearance <= 0. A robot already inside its margin (pushed, or a worker walked
        into it) hits only by going deeper than now (1 cm tolerance), and never deeper than
        ``CONTACT_GUARD`` short of the body itself (``margin`` = the inflation), so that
        decision after decision cannot creep into a shelf 1 cm at a time; once it is that
        close, any deeper than now (1 mm) is a hit, and motions that free it stay admissible.
        """
        touch = -margin + CONTACT_GUARD
        thr = 0.0 if c0 > 0.0 else (max(c0 - 0.01, touch) if c0 > touch else c0 - 1e-3)
        hit = clear <= thr
        any_hit = hit.any(axis=1)
        return np.where(any_hit, self.t[np.argmax(hit, axis=1)], np.inf)
