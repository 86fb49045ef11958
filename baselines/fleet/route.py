"""The drivable shape of a fleet robot's claimed cells: straight runs, quarter arcs, a stop.

The executor of :mod:`baselines.fleet.policy` drives through the centres of the cells it has
claimed. Where the cells turn by 90 degrees, the corner is replaced by a quarter circle of half a
cell's radius, tangent to the two runs at the cell's edges: on a 1 m grid the 0.7 x 0.5 m
footprint then stays inside the three cells of the turn (the entry, the corner and the exit
cell), 0.25 m from the corner of the diagonal cell, so a robot turns while it drives instead of
stopping to turn in place. A reversal (the path goes back the way it came) ends the shape: the
robot stops on that cell's centre and turns in place there. The shape always ends with a stop on
the centre of the last cell, and every point carries the highest speed allowed there, so that a
braking profile ahead of it is a one-liner (:meth:`RouteShape.speed_limit`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class RouteShape:
    """A dense polyline with the arc length and the speed cap of each point.

    Attributes:
        points: (n, 2) points, ``spacing`` apart or closer.
        s: (n,) arc length from the first point, m.
        cap: (n,) the highest speed at each point, m/s (``v_arc`` on arcs, 0 at the end).
    """

    points: NDArray[np.float64]
    s: NDArray[np.float64]
    cap: NDArray[np.float64]

    def project(self, xy: NDArray[np.float64]) -> int:
        """The index of the point nearest to ``xy``."""
        return int(np.argmin(np.hypot(*(self.points - xy).T)))

    def speed_limit(self, index: int, decel: float) -> float:
        """The highest speed at point ``index`` that meets every cap ahead.

        Braking at ``decel`` (m/s²) from that speed reaches every later point at or below its cap.
        """
        ds = self.s[index:] - self.s[index]
        return float(np.min(np.sqrt(self.cap[index:] ** 2 + 2.0 * decel * ds)))

    def remaining(self, index: int) -> float:
        """Arc length from point ``index`` to the end, m."""
        return float(self.s[-1] - self.s[index])


def route_shape(
    centres: NDArray[np.float64],
    *,
    radius: float,
    v_max: float,
    v_arc: float,
    spacing: float = 0.05,
) -> RouteShape:
    """The shape through cell ``centres`` (k, 2), with arcs of ``radius`` at 90-degree turns.

    Args:
        centres: consecutive cell centres, one cell apart along x or y.
        radius: the turn radius, m (half a cell).
        v_max: the cap on straight runs, m/s.
        v_arc: the cap on arcs, m/s.
        spacing: the point spacing, m.

    Returns:
        The shape, truncated at the first reversal; it ends with a cap of 0.
    """
    pts: list[NDArray[np.float64]] = [centres[0]]
    caps: list[float] = [v_max]
    for i in range(1, len(centres)):
        here = centres[i]
        d_in = _unit(here - centres[i - 1])
        d_out = _unit(centres[i + 1] - here) if i + 1 < len(centres) else d_in
        if float(d_in @ d_out) < -0.5:  # a reversal: stop on this centre
            _line(pts, caps, here, spacing, v_max)
            break
        if float(d_in @ d_out) > 0.5:  # straight on (or the last centre)
            _line(pts, caps, here, spacing, v_max)
            continue
        start = here - radius * d_in
        _line(pts, caps, start, spacing, v_max)
        centre = start + radius * d_out
        n = max(2, math.ceil(0.5 * math.pi * radius / spacing))
        for u in np.linspace(0.0, 1.0, n + 1)[1:]:
            phi = 0.5 * math.pi * u
            pts.append(centre - radius * d_out * math.cos(phi) + radius * d_in * math.sin(phi))
            caps.append(v_arc)
        caps[-n - 1] = v_arc  # the arc's first point
    points = np.array(pts)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    cap = np.array(caps)
    cap[-1] = 0.0
    return RouteShape(points, s, cap)


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / float(np.hypot(*v))


def _line(
    pts: list[NDArray[np.float64]],
    caps: list[float],
    to: NDArray[np.float64],
    spacing: float,
    cap: float,
) -> None:
    """Appends points from the last point to ``to`` (included)."""
    frm = pts[-1]
    n = max(1, math.ceil(float(np.hypot(*(to - frm))) / spacing))
    for u in np.linspace(0.0, 1.0, n + 1)[1:]:
        pts.append(frm + u * (to - frm))
        caps.append(cap)
