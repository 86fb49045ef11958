"""Traffic rules for robots sharing aisles: keep right, yield head-on (not in the paper).

Each robot decides alone from its own pose, its target, the floor plan and the dynamic obstacles
it perceives (points with tracked velocities, :mod:`baselines.local_controllers.obstacles`):

- **keep right**: while an obstacle ahead is being approached (inside ``trigger_distance`` and a
  corridor of ±``corridor`` around the line to the target, and not driving away faster than the
  robot), the look-ahead target moves to the right inside the free passage across the
  direction of travel: with L, R the free extents to the left and right of the target (where the
  static clearance stays at least ``min_clearance``), the target shifts by
  (R − L)/2 + ``bias``·(R + L)/2 (the passage centre plus ``bias`` of its half width). Two robots
  meeting in a 2 m aisle then pass on their own right-hand sides without negotiating.
- **yield**: when an oncoming obstacle (moving towards the robot faster than ``oncoming_speed``)
  is inside ``yield_distance``, the robot whose heading lies in [0, π) (world frame) slows to
  ``yield_speed`` and keeps fully right; the other keeps going. Head-on headings differ by about
  π, so exactly one of two meeting robots yields, and both can tell which without talking.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.grid import DistanceField


class TrafficRules:
    """Keep-right target shift and head-on yielding.

    Args:
        bias: share of the free half width to keep right by (0 = passage centre, 1 = hug).
        trigger_distance: obstacles ahead closer than this trigger keep-right, m.
        corridor: half width of the corridor ahead that counts, m.
        min_clearance: static clearance the shifted target keeps, m.
        max_shift: largest target shift, m.
        yield_distance: an oncoming obstacle closer than this triggers yielding, m.
        yield_speed: speed cap while yielding, m/s.
        oncoming_speed: closing speed of the obstacle itself that makes it "oncoming", m/s.
    """

    def __init__(
        self,
        *,
        bias: float = 0.8,
        trigger_distance: float = 6.0,
        corridor: float = 1.2,
        min_clearance: float = 0.4,
        max_shift: float = 1.2,
        yield_distance: float = 3.0,
        yield_speed: float = 0.3,
        oncoming_speed: float = 0.3,
    ) -> None:
        if not (0 <= bias <= 1 and trigger_distance > 0 and corridor > 0 and yield_speed >= 0):
            raise ConfigError(
                "traffic needs 0 <= bias <= 1, trigger_distance, corridor > 0, yield_speed >= 0"
            )
        self.bias, self.trigger_distance, self.corridor = bias, trigger_distance, corridor
        self.min_clearance, self.max_shift = min_clearance, max_shift
        self.yield_distance, self.yield_speed = yield_distance, yield_speed
        self.oncoming_speed = oncoming_speed
        self.active = False
        self.yielding = False

    def _extent(
        self, field: DistanceField, p: NDArray[np.float64], n: NDArray[np.float64]
    ) -> float:
        """Free distance from ``p`` along ``n`` keeping ``min_clearance`` (0 if p itself is not)."""
        s = np.arange(0.0, self.max_shift + 1e-9, 0.05)
        ok = field.query(p[0] + s * n[0], p[1] + s * n[1]) >= self.min_clearance
        if not ok[0]:
            return 0.0
        bad = np.flatnonzero(~ok)
        return float(s[bad[0] - 1]) if bad.size else float(s[-1])

    def apply(
        self,
        pose: NDArray[np.float64],
        speed: float,
        target: NDArray[np.float64],
        points: NDArray[np.float64],
        velocities: NDArray[np.float64] | None,
        field: DistanceField,
    ) -> tuple[NDArray[np.float64], float | None]:
        """The (possibly shifted) target and a speed cap (None when not yielding)."""
        self.active = self.yielding = False
        if len(points) == 0:
            return target, None
        d = target - pose[:2]
        dist = float(np.hypot(*d))
        if dist < 1e-6:
            return target, None
        u = d / dist  # direction of travel
        rel = points - pose[:2]
        along = rel @ u
        across = rel[:, 0] * u[1] - rel[:, 1] * u[0]
        vel = np.zeros_like(points) if velocities is None else velocities
        v_along = vel @ u
        ahead = (along > 0) & (along < self.trigger_distance) & (np.abs(across) < self.corridor)
        approaching = ahead & (v_along < speed - 0.1)
        if not approaching.any():
            return target, None
        self.active = True
        oncoming = approaching & (v_along < -self.oncoming_speed) & (along < self.yield_distance)
        heading = pose[2] % (2 * math.pi)
        self.yielding = bool(oncoming.any()) and heading < math.pi
        bias = 1.0 if self.yielding else self.bias
        right = np.array([u[1], -u[0]])
        r_ext = self._extent(field, target, right)
        l_ext = self._extent(field, target, -right)
        shift = 0.5 * (r_ext - l_ext) + bias * 0.5 * (r_ext + l_ext)
        shift = min(max(shift, -l_ext), r_ext)
        cap = self.yield_speed if self.yielding else None
        return target + shift * right, cap
