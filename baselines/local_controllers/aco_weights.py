"""Pheromone-adapted DWA weights of the improved ACO-DWA (eqs 19-22, Steps 3-6).

docs/algorithms.md §3.1-3.2 give the reading implemented here.

Each control step, from the lidar alone:

- Step 3: cluster the scan inside ±90°, 3 m into K obstacles (D_i, θ_i); the area is *dense* when
  K ≥ K_th = 3 (the paper's "M" read as K).
- Outside dense areas (l, m, n) = w_open and known gap pheromones relax towards τ0_g.
- In a dense area, for bearing-adjacent obstacles (i, j):
  D_ij = √(D_i² + D_j² − 2·D_i·D_j·cos(θ_i − θ_j)) (eq 19, with the law of cosines' factor 2),
  D_s(i, j) = a·ψ_ij/ω_max + b·u_max/u̇_a (eq 20, ψ_ij the heading change to aim at the gap),
  ĝ_ij = D_ij − W and passable ⇔ ĝ_ij > σ·D_s (eq 21, inverted and width-corrected).
- Step 5: each admissible DWA candidate (an "ant") that crosses a gap deposits the guarded dynamic
  pheromone Δ of eq (22), clipped to [−1, 1]; the gap's caution pheromone follows the
  MMAS-bounded EMA τ_g ← clip((1−ρ_g)·τ_g + ρ_g·(0.5 + 0.5·mean Δ), 0, 1). Gaps are keyed by the
  two obstacles' identities (shelf-block ids from the floor plan, quantised positions for
  robots and workers), so pheromone persists across steps.
- Step 6: ζ = τ of the gap crossed by the best-heading admissible candidate (else the mean τ of
  the area's gaps) and (l, m, n) = (1 − ζ)·w_open + ζ·w_caution, renormalised to sum 1.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.grid import OccupancyGrid
from acodwa_env.kinematics import DriveLimits
from acodwa_env.policy import EpisodeContext
from baselines.local_controllers.critics import Rollouts
from baselines.local_controllers.kernels import crossings_kernel, gap_deposit_kernel
from baselines.local_controllers.scan import Obstacle, Scan, cluster_obstacles

TERMS = ("heading", "clearance", "velocity")
W_OPEN = (0.45, 0.30, 0.25)
W_CAUTION = (0.25, 0.60, 0.15)
EQ22_MODES = ("literal_guarded", "sign_consistent")


def obstacle_pair_distance(d_i: ArrayLike, d_j: ArrayLike, th_i: ArrayLike, th_j: ArrayLike):
    """Eq (19) with the factor 2: the chord between the nearest points of two obstacles.

    Args:
        d_i: D_i, range of obstacle i, metres.
        d_j: D_j, range of obstacle j, metres.
        th_i: θ_i, bearing of obstacle i, rad.
        th_j: θ_j, bearing of obstacle j, rad.

    Returns:
        D_ij in metres (broadcast shape of the inputs).
    """
    d_i, d_j = np.asarray(d_i, dtype=np.float64), np.asarray(d_j, dtype=np.float64)
    sq = d_i**2 + d_j**2 - 2.0 * d_i * d_j * np.cos(np.asarray(th_i) - np.asarray(th_j))
    return np.sqrt(np.maximum(sq, 0.0))


def pass_through_index(
    psi: ArrayLike, limits: DriveLimits, *, a: float = 0.6, b: float = 0.4
) -> NDArray[np.float64]:
    """Eq (20): D_s = a·ψ/ω_max + b·u_max/u̇_a, a pair-dependent index in seconds.

    Args:
        psi: heading change needed to aim at the gap, rad (θ_max of the paper).
        limits: drive limits (ω_max, u_max and u̇_a = a_lin).
        a: turning-time coefficient (paper: 0.6).
        b: acceleration-time coefficient (paper: 0.4).

    Returns:
        D_s, same shape as ``psi``.
    """
    return a * np.abs(np.asarray(psi, dtype=np.float64)) / limits.w_max + (
        b * limits.v_max / limits.a_lin
    )


def is_passable(effective_gap: ArrayLike, d_s: ArrayLike, sigma: float = 0.3):
    """Eq (21) corrected: passable ⇔ ĝ_ij = D_ij − W > σ·D_s(i, j)."""
    return np.asarray(effective_gap) > sigma * np.asarray(d_s)


def dynamic_pheromone(
    effective_gap: ArrayLike,
    s_min: float,
    s_max: float,
    delta: float,
    *,
    eps: float = 0.1,
    mode: str = "literal_guarded",
    guard: float = 0.02,
) -> NDArray[np.float64]:
    """Eq (22), guarded: the caution deposit Δ ∈ [−1, 1] of one ant crossing a gap.

    ``ĝ ≤ s_min + guard`` gives +1 (the printed formula divides by zero there and changes sign
    below). Otherwise, if δ > ε or ``mode == "sign_consistent"``, Δ = (s_max − ĝ)/(ĝ − s_min)
    (monotone non-increasing in ĝ: +1 for tight gaps, 0 at ĝ = s_max, → −1 for roomy ones);
    else the printed second branch Δ = (ĝ − s_max)/(ĝ − s_min). The result is clipped to [−1, 1].

    Args:
        effective_gap: ĝ = D_ij − W, metres.
        s_min: σ·D_smin, metres.
        s_max: σ·D_smax, metres.
        delta: δ = D_smax − D_smin.
        eps: ε of eq (22).
        mode: ``"literal_guarded"`` or ``"sign_consistent"``.
        guard: width of the +1 guard above s_min, metres.

    Returns:
        Δ, same shape as ``effective_gap``.
    """
    if mode not in EQ22_MODES:
        raise ConfigError(f"eq22_mode must be one of {EQ22_MODES}, got {mode!r}")
    g = np.asarray(effective_gap, dtype=np.float64)
    denom = np.where(g - s_min > 1e-12, g - s_min, 1.0)
    consistent = delta > eps or mode == "sign_consistent"
    d = (s_max - g) / denom if consistent else (g - s_max) / denom
    return np.clip(np.where(g <= s_min + guard, 1.0, d), -1.0, 1.0)


def blend_weights(
    zeta: float, w_open: Sequence[float] = W_OPEN, w_caution: Sequence[float] = W_CAUTION
) -> tuple[float, float, float]:
    """Step 6: (l, m, n) = (1 − ζ)·w_open + ζ·w_caution, renormalised to sum 1."""
    z = min(max(float(zeta), 0.0), 1.0)
    w = [(1.0 - z) * o + z * c for o, c in zip(w_open, w_caution, strict=True)]
    s = sum(w)
    return (w[0] / s, w[1] / s, w[2] / s)


@dataclass(frozen=True)
class Gap:
    """A passage between two bearing-adjacent obstacles.

    Attributes:
        key: sorted pair of obstacle identities (persistent pheromone key).
        a: world nearest point of the first obstacle.
        b: world nearest point of the second obstacle.
        distance: D_ij (eq 19), metres.
        psi: heading change to aim at the gap midpoint, rad.
        d_s: D_s (eq 20).
        effective: ĝ = D_ij − W, metres.
        passable: eq (21).
    """

    key: tuple[object, ...]
    a: NDArray[np.float64]
    b: NDArray[np.float64]
    distance: float
    psi: float
    d_s: float
    effective: float
    passable: bool


def crossings(rollouts: Rollouts, gaps: Sequence[Gap], backend: str = "numba") -> NDArray[np.bool_]:
    """Which rollouts cross which gap segment within the horizon.

    Args:
        rollouts: the candidates.
        gaps: the gaps.
        backend: ``"numba"`` (:func:`~baselines.local_controllers.kernels.crossings_kernel`) or
            ``"numpy"`` (this function's broadcast reference).

    Returns:
        (n_candidates, n_gaps) booleans.
    """
    n = len(rollouts)
    if not gaps:
        return np.zeros((n, 0), dtype=bool)
    if backend == "numba":
        x0, y0, _ = rollouts.start
        a = np.ascontiguousarray(np.stack([g.a for g in gaps]), dtype=np.float64)
        b = np.ascontiguousarray(np.stack([g.b for g in gaps]), dtype=np.float64)
        xs = np.ascontiguousarray(rollouts.x, dtype=np.float64)
        ys = np.ascontiguousarray(rollouts.y, dtype=np.float64)
        return crossings_kernel(float(x0), float(y0), xs, ys, a, b)
    x0, y0, _ = rollouts.start
    px = np.concatenate([np.full((n, 1), x0), rollouts.x], axis=1)
    py = np.concatenate([np.full((n, 1), y0), rollouts.y], axis=1)
    p = np.stack([px[:, :-1], py[:, :-1]], axis=-1)[:, :, None, :]  # (n, T, 1, 2)
    q = np.stack([px[:, 1:], py[:, 1:]], axis=-1)[:, :, None, :]
    a = np.stack([g.a for g in gaps])  # (G, 2)
    b = np.stack([g.b for g in gaps])

    def cross(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    ab = b - a
    d1, d2 = cross(ab, p - a), cross(ab, q - a)
    qp = q - p
    d3, d4 = cross(qp, a - p), cross(qp, b - p)
    hit = (d1 * d2 <= 0) & (d3 * d4 <= 0) & ((d1 != 0) | (d2 != 0))
    return hit.any(axis=1)


class GapPheromoneWeights:
    """The improved ACO-DWA weight adapter (a ``dwa.WeightAdapter``).

    Args:
        k_th: density threshold K_th (obstacles).
        sigma: σ of eqs (21)-(22), metres per unit of D_s.
        a: eq (20) turning coefficient.
        b: eq (20) acceleration coefficient.
        rho_g: gap pheromone rate ρ_g.
        tau0_g: initial (and relaxation) gap pheromone τ0_g.
        eps: ε of eq (22).
        eq22_mode: ``"literal_guarded"`` or ``"sign_consistent"``.
        w_open: (l, m, n) in open space.
        w_caution: (l, m, n) at full caution.
        hard_gap_filter: drop candidates crossing a gap that fails eq (21).
        sensing_range: obstacles farther than this are ignored, metres.
        fov: sensing window centred on the heading, rad.
        jump: range jump that separates clusters, metres.
        dynamic_quantum: quantisation of dynamic obstacle identities, metres.
        backend: ``"kernel"`` (Step 5's crossings in one numba call) or ``"reference"`` (the
            numpy code); both deposit the same pheromone.
    """

    def __init__(
        self,
        *,
        k_th: int = 3,
        sigma: float = 0.3,
        a: float = 0.6,
        b: float = 0.4,
        rho_g: float = 0.2,
        tau0_g: float = 0.5,
        eps: float = 0.1,
        eq22_mode: str = "literal_guarded",
        w_open: Sequence[float] = W_OPEN,
        w_caution: Sequence[float] = W_CAUTION,
        hard_gap_filter: bool = False,
        sensing_range: float = 3.0,
        fov: float = math.pi,
        jump: float = 0.3,
        dynamic_quantum: float = 1.0,
        backend: str = "kernel",
    ) -> None:
        if backend not in ("kernel", "reference"):
            raise ConfigError(f"backend must be 'kernel' or 'reference', got {backend!r}")
        self.backend = backend
        if eq22_mode not in EQ22_MODES:
            raise ConfigError(f"eq22_mode must be one of {EQ22_MODES}, got {eq22_mode!r}")
        for name, w in (("w_open", w_open), ("w_caution", w_caution)):
            if len(w) != 3 or any(x < 0 for x in w) or sum(w) <= 0:
                raise ConfigError(f"{name} must be three weights >= 0 (l, m, n), got {w}")
        if not (0 < rho_g <= 1 and 0 <= tau0_g <= 1 and k_th >= 1):
            raise ConfigError(
                f"need 0 < rho_g <= 1, 0 <= tau0_g <= 1, k_th >= 1; got {rho_g}, {tau0_g}, {k_th}"
            )
        self.k_th, self.sigma, self.a, self.b = int(k_th), sigma, a, b
        self.rho_g, self.tau0_g, self.eps, self.eq22_mode = rho_g, tau0_g, eps, eq22_mode
        self.w_open, self.w_caution = tuple(w_open), tuple(w_caution)
        self.hard_gap_filter = hard_gap_filter
        self.sensing_range, self.fov, self.jump = sensing_range, fov, jump
        self.dynamic_quantum = dynamic_quantum
        self.limits = DriveLimits()
        self.robot_width = 0.5
        self.grid: OccupancyGrid | None = None
        self.pheromone: dict[tuple[object, ...], float] = {}
        self._keys: dict[tuple[object, ...], tuple[object, ...]] = {}
        self._set_state([], [], 0.0, blend_weights(0.0, self.w_open, self.w_caution))

    def _set_state(
        self, obstacles: list[Obstacle], gaps: list[Gap], zeta: float, lmn: tuple[float, ...]
    ) -> None:
        self.obstacles, self.gaps, self.zeta = obstacles, gaps, zeta
        self.k = len(obstacles)
        self.dense = self.k >= self.k_th
        self.current_weights = dict(zip(TERMS, lmn, strict=True))

    def reset(self, context: EpisodeContext) -> None:
        """Clears the gap pheromone and takes the robot model and floor plan."""
        self.limits = context.robot.limits
        self.robot_width = float(context.robot.width)
        self.grid = context.layout.grid
        self.pheromone = {}
        self._keys = {}
        self._set_state([], [], 0.0, blend_weights(0.0, self.w_open, self.w_caution))

    def find_gaps(self, obstacles: Sequence[Obstacle], pose: Sequence[float]) -> list[Gap]:
        """Bearing-adjacent obstacle pairs with eqs (19)-(21)."""
        gaps: list[Gap] = []
        x, y, th = pose
        for o1, o2 in itertools.pairwise(obstacles):
            if o1.identity == o2.identity:
                continue
            d_ij = float(obstacle_pair_distance(o1.distance, o2.distance, o1.bearing, o2.bearing))
            mid = 0.5 * (o1.point + o2.point)
            psi = abs(math.remainder(math.atan2(mid[1] - y, mid[0] - x) - th, 2 * math.pi))
            d_s = float(pass_through_index(psi, self.limits, a=self.a, b=self.b))
            eff = d_ij - self.robot_width
            key = self._pair_key(o1.identity, o2.identity)
            passable = bool(is_passable(eff, d_s, self.sigma))
            gaps.append(Gap(key, o1.point, o2.point, d_ij, psi, d_s, eff, passable))
        return gaps

    def _pair_key(self, a: tuple[object, ...], b: tuple[object, ...]) -> tuple[object, ...]:
        """The pheromone key of a gap: both identities sorted by repr (memoised, repr is slow)."""
        key = self._keys.get((a, b))
        if key is None:
            key = self._keys[(a, b)] = tuple(sorted((a, b), key=repr))
        return key

    def update(
        self,
        *,
        scan: Scan,
        rollouts: Rollouts,
        admissible: NDArray[np.bool_],
        scores: Mapping[str, NDArray[np.float64]],
        weights: Mapping[str, float],
    ) -> tuple[dict[str, float], NDArray[np.bool_] | None]:
        """Steps 3-6 for one control step.

        Args:
            scan: the processed scan.
            rollouts: the DWA candidates ("ants").
            admissible: U before this adapter (eq 17).
            scores: raw critic scores (the heading term picks the intended passage).
            weights: the controller's nominal weights (other critics keep their share).

        Returns:
            The weights to use now, and the hard gap filter mask (None when off).
        """
        if self.grid is None:
            raise RuntimeError("call reset(context) before update()")
        obstacles = cluster_obstacles(
            scan,
            self.grid,
            jump=self.jump,
            sensing_range=self.sensing_range,
            fov=self.fov,
            dynamic_quantum=self.dynamic_quantum,
        )
        mask: NDArray[np.bool_] | None = None
        if len(obstacles) < self.k_th:  # Step 3/4: open area
            for key, tau in list(self.pheromone.items()):
                tau = (1 - self.rho_g) * tau + self.rho_g * self.tau0_g
                if abs(tau - self.tau0_g) < 1e-3:
                    del self.pheromone[key]
                else:
                    self.pheromone[key] = tau
            lmn = blend_weights(0.0, self.w_open, self.w_caution)
            self._set_state(obstacles, [], 0.0, lmn)
            return self._merge(weights, lmn), mask
        gaps = self.find_gaps(obstacles, scan.pose)
        zeta = self.tau0_g
        if gaps:
            zeta = self._deposit(gaps, rollouts, admissible, scores)
            if self.hard_gap_filter:
                cross = crossings(rollouts, gaps)
                bad = np.array([not g.passable for g in gaps])
                mask = np.asarray(~cross[:, bad].any(axis=1)) if bad.any() else None
        lmn = blend_weights(zeta, self.w_open, self.w_caution)
        self._set_state(obstacles, gaps, zeta, lmn)
        return self._merge(weights, lmn), mask

    def _deposit(
        self,
        gaps: list[Gap],
        rollouts: Rollouts,
        admissible: NDArray[np.bool_],
        scores: Mapping[str, NDArray[np.float64]],
    ) -> float:
        """Step 5: ants deposit eq (22) on the gaps they cross; returns ζ (Step 6)."""
        d_s = np.array([g.d_s for g in gaps])
        eff = np.array([g.effective for g in gaps])
        ds_max, ds_min = float(d_s.max()), float(d_s.min())
        delta = ds_max - ds_min
        dep = dynamic_pheromone(
            eff, self.sigma * ds_min, self.sigma * ds_max, delta, eps=self.eps, mode=self.eq22_mode
        )
        heading = scores.get("heading")
        n_g, best_crosses = self._crossing_counts(gaps, rollouts, admissible, heading)
        for g, gap in enumerate(gaps):
            tau = self.pheromone.get(gap.key, self.tau0_g)
            if n_g[g] > 0:  # every crossing ant of this gap deposits the same Δ(ĝ)
                tau = (1 - self.rho_g) * tau + self.rho_g * (0.5 + 0.5 * float(dep[g]))
                tau = min(max(tau, 0.0), 1.0)
            self.pheromone[gap.key] = tau
        if heading is not None and admissible.any():
            crossed = np.nonzero(best_crosses)[0]
            if crossed.size:  # the intended passage (first crossed gap in bearing order)
                return self.pheromone[gaps[int(crossed[0])].key]
        return float(np.mean([self.pheromone[g.key] for g in gaps]))

    def _crossing_counts(
        self,
        gaps: list[Gap],
        rollouts: Rollouts,
        admissible: NDArray[np.bool_],
        heading: NDArray[np.float64] | None,
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Per gap, the admissible ants crossing it and whether the best-heading one does.

        The latter is all False without a heading term or an admissible ant.

        ``backend="kernel"``: one call of
        :func:`~baselines.local_controllers.kernels.gap_deposit_kernel`; ``"reference"``: the
        numpy code below. Both give the same counts and gaps.
        """
        if self.backend == "kernel":
            x0, y0, _ = rollouts.start
            a = np.array([g.a for g in gaps], dtype=np.float64)
            b = np.array([g.b for g in gaps], dtype=np.float64)
            h = np.zeros(len(rollouts)) if heading is None else heading
            counts, best = gap_deposit_kernel(float(x0), float(y0), rollouts.x, rollouts.y, a, b,
                                          admissible, h)  # fmt: skip
            if heading is None:
                best[:] = False
            return counts, best
        cross = crossings(rollouts, gaps) & admissible[:, None]
        best = np.zeros(len(gaps), dtype=bool)
        if heading is not None and admissible.any():
            best = cross[int(np.argmax(np.where(admissible, heading, -np.inf)))]
        return cross.sum(axis=0), best

    @staticmethod
    def _merge(weights: Mapping[str, float], lmn: tuple[float, ...]) -> dict[str, float]:
        """Replaces (l, m, n) and keeps the share of any additional critic."""
        out = dict(weights)
        share = sum(weights.get(t, 0.0) for t in TERMS)
        share = share if share > 0 else 1.0
        for t, v in zip(TERMS, lmn, strict=True):
            out[t] = v * share
        total = sum(out.values())
        return {k: v / total for k, v in out.items()}
