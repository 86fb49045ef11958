"""The DWA objective's pieces (eq 18): nominal weights, term normalisation, smoothing, decisions.

G = l·h̃ + m·c̃ + n·ṽ with each term normalised over the admissible set U (min-max by default,
the "divide by sum" option of docs/algorithms.md §1.2 for faithfulness ablations) and
l + m + n = 1; the optional σ-smoothing of eq (18) is a 3 × 3 box mean over the (u, ω) grid. A
:class:`WeightAdapter` (the improved ACO-DWA, eqs 19-22) may replace (l, m, n) every step.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from acodwa_env.policy import EpisodeContext
from baselines.local_controllers.critics import Rollouts
from baselines.local_controllers.scan import Scan

NOMINAL_WEIGHTS: dict[str, float] = {"heading": 0.45, "clearance": 0.30, "velocity": 0.25}


class WeightAdapter(Protocol):
    """Replaces the objective weights each step (the improved ACO-DWA, eqs 19-22)."""

    def reset(self, context: EpisodeContext) -> None:
        """Clears per-episode state."""
        ...

    def update(
        self,
        *,
        scan: Scan,
        rollouts: Rollouts,
        admissible: NDArray[np.bool_],
        scores: Mapping[str, NDArray[np.float64]],
        weights: Mapping[str, float],
    ) -> tuple[dict[str, float], NDArray[np.bool_] | None]:
        """Returns the weights to use now and an optional extra admissibility mask."""
        ...


@dataclass
class Decision:
    """One DWA decision.

    Attributes:
        v: chosen linear velocity, m/s.
        w: chosen angular velocity, rad/s.
        trajectory: (T+1, 2) predicted positions of the chosen candidate (start included).
        n_candidates: sampled candidates.
        n_admissible: |U| (eq 17).
        weights: the (l, m, n, ...) weights used, by critic name.
        breakdown: per critic, the chosen candidate's raw and normalised score.
        recovery: None, ``"brake"`` (U empty), ``"rotate"`` (stall escape) or ``"wait"`` (a
            turn in place would sweep into a dynamic obstacle, ``dynamic_ttc``).
        predicted_clearance: the footprint clearance (m, floor plan and dynamic points) that the
            controller predicted for the chosen command over its horizon (negative: contact
            predicted), or None when the controller does not predict one (diagnostics).
    """

    v: float
    w: float
    trajectory: NDArray[np.float64]
    n_candidates: int
    n_admissible: int
    weights: dict[str, float]
    breakdown: dict[str, tuple[float, float]] = field(default_factory=dict)
    recovery: str | None = None
    predicted_clearance: float | None = None

    @property
    def mode(self) -> str:
        """The controller mode of this decision, for diagnostics.

        ``"dwa"`` (the objective chose), ``"turn_in_place"`` (the objective chose u = 0),
        ``"brake"`` (U = ∅, eq 17), ``"escape:<phase>"`` (the stall escape: ``rotate``,
        ``yield``, ``wait``, ``force``), ``"stop"`` (the tracker's time-to-collision stop);
        ``"track"`` for a decision of a controller without an admissible set (the tracker).
        """
        if self.recovery in ("brake", "stop"):
            return self.recovery
        if self.recovery is not None:
            return f"escape:{self.recovery}"
        if abs(self.v) < 0.02 and abs(self.w) > 0.05:
            return "turn_in_place"
        return "dwa" if self.n_candidates > 1 else "track"


def normalise(
    term: NDArray[np.float64], mask: NDArray[np.bool_], mode: str, min_span: float = 0.0
) -> NDArray[np.float64]:
    """Normalises a term over the admissible set (eq 18, docs/algorithms.md §1.6).

    Args:
        term: (n,) raw scores.
        mask: (n,) admissible candidates.
        mode: ``"minmax"`` ((x − min)/max(max − min, min_span), Fox) or ``"sum"`` (x/Σx, the
            §1.2 option).
        min_span: smallest denominator of the min-max form, in the term's units. Plain min-max
            stretches any spread to [0, 1]: 8 cm of clearance difference between turning in
            place and standing then outweighs 1.2 rad of heading, and the robot stands still
            facing away from its target (observed in the env).

    Returns:
        (n,) normalised scores, 0 outside ``mask`` and where the term does not discriminate.
    """
    out = np.zeros_like(term, dtype=np.float64)
    vals = term[mask]
    if vals.size == 0:
        return out
    if mode == "minmax":
        lo, hi = float(vals.min()), float(vals.max())
        span = max(hi - lo, min_span)
        if span > 1e-12:
            out[mask] = (vals - lo) / span
    else:
        total = float(np.abs(vals).sum())
        if total > 1e-12:
            out[mask] = vals / total
    return out


def smooth(
    g: NDArray[np.float64], ok: NDArray[np.bool_], n_v: int, n_w: int
) -> NDArray[np.float64]:
    """3 × 3 box mean of G over admissible neighbours on the (u, ω) grid (eq 18's σ)."""
    gg = np.where(ok, g, 0.0).reshape(n_v, n_w)
    cnt = ok.astype(np.float64).reshape(n_v, n_w)
    pg, pc = np.pad(gg, 1), np.pad(cnt, 1)
    sg = sum(pg[i : i + n_v, j : j + n_w] for i in range(3) for j in range(3))
    sc = sum(pc[i : i + n_v, j : j + n_w] for i in range(3) for j in range(3))
    return (sg / np.maximum(sc, 1.0)).ravel()
