"""Dynamic obstacles for the DWA: lidar, camera or both, and their velocities.

A planner may use the floor plan, its own pose, its goal, its lidar and its camera detections,
never other robots' true states. This module builds the dynamic obstacle points the DWA checks
its rollouts against (``obstacle_source``):

- ``lidar``: hits off the static map (:func:`baselines.local_controllers.scan.process_scan`);
- ``camera``: static obstacles from the floor plan only (a virtual scan of the distance field,
  :func:`virtual_ranges`) and dynamic obstacles only from the camera detections, each placed as
  a footprint-sized set of points at its range and bearing with its class size
  (:data:`CLASS_SHAPES`: robot 0.7 x 0.5 m, worker r = 0.25 m, cart 1.0 x 0.6 m; unknown = robot);
- ``fused``: the lidar scan plus the camera points.

:class:`ObstacleTracker` clusters the dynamic points (single link), associates clusters across
steps by nearest neighbour (gated, on the predicted position) and estimates each track's velocity
by a least-squares slope over its last positions; every point of a cluster gets its track's
velocity. The DWA then predicts the points along their velocity over the rollout horizon.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.grid import DistanceField
from baselines.local_controllers.scan import Scan, process_scan

OBSTACLE_SOURCES = ("lidar", "camera", "fused")
#: class -> (length, width) of a rectangle, or (diameter, 0) for a circle.
CLASS_SHAPES: dict[str, tuple[float, float]] = {
    "robot": (0.7, 0.5),
    "worker": (0.5, 0.0),
    "cart": (1.0, 0.6),
}
_CLASS_ORDER = ("robot", "worker", "cart")  # detection columns 2, 3, 4


def detection_centres(
    detections: NDArray[np.floating], pose: NDArray[np.float64]
) -> tuple[NDArray[np.float64], list[str]]:
    """World centres and class names of the valid rows of a ``(n_slots, 6)`` detection array."""
    det = np.asarray(detections, dtype=np.float64).reshape(-1, 6)
    det = det[det[:, 5] > 0.5]
    a = pose[2] + det[:, 1]
    centres = np.stack([pose[0] + det[:, 0] * np.cos(a), pose[1] + det[:, 0] * np.sin(a)], axis=1)
    names = [_CLASS_ORDER[int(np.argmax(r[2:5]))] if r[2:5].max() > 0.5 else "robot" for r in det]
    return centres, names


def shape_points(
    centre: NDArray[np.float64], heading: float, name: str, spacing: float = 0.1
) -> NDArray[np.float64]:
    """Points on the outline of a class-sized obstacle (rectangle or circle) at ``centre``."""
    length, width = CLASS_SHAPES.get(name, CLASS_SHAPES["robot"])
    if width == 0.0:  # circle of diameter `length`
        r = 0.5 * length
        k = max(math.ceil(2 * math.pi * r / spacing), 6)
        a = np.linspace(0.0, 2 * math.pi, k, endpoint=False)
        return centre + r * np.stack([np.cos(a), np.sin(a)], axis=1)
    hl, hw = 0.5 * length, 0.5 * width
    nx, ny = max(math.ceil(length / spacing), 1), max(math.ceil(width / spacing), 1)
    xs, ys = np.linspace(-hl, hl, nx + 1), np.linspace(-hw, hw, ny + 1)
    local = np.concatenate(
        [
            np.stack([xs, np.full_like(xs, hw)], 1),
            np.stack([xs, np.full_like(xs, -hw)], 1),
            np.stack([np.full_like(ys[1:-1], hl), ys[1:-1]], 1),
            np.stack([np.full_like(ys[1:-1], -hl), ys[1:-1]], 1),
        ]
    )
    c, s = math.cos(heading), math.sin(heading)
    return centre + local @ np.array([[c, s], [-s, c]])


def camera_points(
    detections: NDArray[np.floating], pose: NDArray[np.float64], spacing: float = 0.1
) -> NDArray[np.float64]:
    """All detections as outline points; rectangles are aligned with the line of sight.

    The camera gives no orientation; along the line of sight is right for the head-on meetings
    in aisles that matter most, and the DWA's margin covers the rest.
    """
    centres, names = detection_centres(detections, pose)
    if not names:
        return np.zeros((0, 2))
    parts = []
    for c, name in zip(centres, names, strict=True):
        heading = math.atan2(c[1] - pose[1], c[0] - pose[0])
        parts.append(shape_points(c, heading, name, spacing))
    return np.concatenate(parts)


@njit(cache=True)
def _march(values, ox, oy, res, x0, y0, angles, max_range):
    """Sphere tracing of rays through the distance field (0 outside the map = a wall)."""
    out = np.full(angles.size, max_range)
    for i in range(angles.size):
        c, s = math.cos(angles[i]), math.sin(angles[i])
        d = 0.0
        while d < max_range:
            x, y = x0 + d * c, y0 + d * s
            ix, iy = math.floor((x - ox) / res), math.floor((y - oy) / res)
            if ix < 0 or iy < 0 or ix >= values.shape[1] or iy >= values.shape[0]:
                q = 0.0
            else:
                q = float(values[iy, ix])
            if q <= 0.02:
                out[i] = d
                break
            d += max(q, 0.02)
    return out


def virtual_ranges(
    field_: DistanceField,
    pose: NDArray[np.float64],
    angles: NDArray[np.float64],
    max_range: float,
    circles: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Ranges a lidar would measure against the floor plan (and optional circles (k, 3))."""
    vals = np.ascontiguousarray(field_.values, dtype=np.float32)
    a = float(pose[2]) + np.asarray(angles, dtype=np.float64)
    r = _march(vals, float(field_.origin[0]), float(field_.origin[1]), float(field_.resolution),
               float(pose[0]), float(pose[1]), a, float(max_range))  # fmt: skip
    if circles is not None and len(circles):
        c = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
        dx, dy = np.cos(a)[:, None], np.sin(a)[:, None]
        fx, fy = pose[0] - c[None, :, 0], pose[1] - c[None, :, 1]
        b = fx * dx + fy * dy
        disc = b**2 - (fx**2 + fy**2 - c[None, :, 2] ** 2)
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        t = np.where((disc >= 0) & (t >= 0), t, np.inf)
        r = np.minimum(r, t.min(axis=1))
    return r


def _cluster(points: NDArray[np.float64], link: float) -> NDArray[np.int64]:
    """Single-link labels of points in scan order (consecutive points, then nearby clusters)."""
    n = len(points)
    labels = np.zeros(n, dtype=np.int64)
    if n == 0:
        return labels
    gaps = np.hypot(*np.diff(points, axis=0).T) > link
    labels[1:] = np.cumsum(gaps)
    # merge clusters with any pair of points within `link` (wrap-around, interleaved rays)
    k = int(labels[-1]) + 1
    if k > 1:
        d = np.hypot(*(points[:, None, :] - points[None, :, :]).T)
        parent = list(range(k))

        def find(i: int) -> int:
            while parent[i] != i:
                i = parent[i]
            return i

        ii, jj = np.nonzero(d < link)
        for i, j in zip(labels[ii], labels[jj], strict=True):
            ri, rj = find(int(i)), find(int(j))
            if ri != rj:
                parent[max(ri, rj)] = min(ri, rj)
        roots = np.array([find(int(i)) for i in labels])
        _, labels = np.unique(roots, return_inverse=True)
    return labels


@dataclass
class Track:
    """A tracked dynamic obstacle: recent centroid positions and times, and its velocity."""

    positions: list[NDArray[np.float64]] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    velocity: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))

    def predict(self, time: float) -> NDArray[np.float64]:
        """Position extrapolated to ``time``."""
        return self.positions[-1] + self.velocity * (time - self.times[-1])


class ObstacleTracker:
    """Nearest-neighbour tracking of dynamic point clusters and their velocities.

    Args:
        link: points closer than this belong to one obstacle, m.
        gate: largest distance between a predicted track and a new cluster, m.
        history: positions kept per track for the velocity fit.
        min_samples: positions needed before a velocity is reported.
        max_speed: velocity estimates are clipped to this, m/s.
        min_speed: slower estimates count as standing still (centroid jitter), m/s.
        max_age: tracks unseen for longer are dropped, s.
    """

    def __init__(
        self,
        *,
        link: float = 0.5,
        gate: float = 0.8,
        history: int = 6,
        min_samples: int = 3,
        max_speed: float = 2.5,
        min_speed: float = 0.2,
        max_age: float = 0.5,
    ) -> None:
        if not (link > 0 and gate > 0 and history >= 2 and 2 <= min_samples <= history):
            raise ConfigError("tracker needs link, gate > 0 and 2 <= min_samples <= history")
        self.link, self.gate, self.history, self.min_samples = link, gate, history, min_samples
        self.max_speed, self.min_speed, self.max_age = max_speed, min_speed, max_age
        self.tracks: list[Track] = []

    def reset(self) -> None:
        """Forgets all tracks."""
        self.tracks = []

    def update(self, points: NDArray[np.float64], time: float) -> NDArray[np.float64]:
        """Associates this step's points with the tracks; returns (p, 2) point velocities."""
        self.tracks = [tr for tr in self.tracks if time - tr.times[-1] <= self.max_age]
        vel = np.zeros((len(points), 2))
        if len(points) == 0:
            return vel
        labels = _cluster(points, self.link)
        k = int(labels.max()) + 1
        cents = np.stack([points[labels == i].mean(axis=0) for i in range(k)])
        matched: dict[int, Track] = {}
        if self.tracks:
            pred = np.stack([tr.predict(time) for tr in self.tracks])
            d = np.hypot(*(cents[:, None, :] - pred[None, :, :]).T).T  # (k, tracks)
            used: set[int] = set()
            for flat in np.argsort(d, axis=None):
                ci, ti = divmod(int(flat), d.shape[1])
                if d[ci, ti] > self.gate:
                    break
                if ci in matched or ti in used:
                    continue
                matched[ci] = self.tracks[ti]
                used.add(ti)
        for ci in range(k):
            tr = matched.get(ci)
            if tr is None:
                tr = Track()
                self.tracks.append(tr)
            tr.positions.append(cents[ci])
            tr.times.append(time)
            del tr.positions[: -self.history], tr.times[: -self.history]
            tr.velocity = self._fit(tr)
            vel[labels == ci] = tr.velocity
        return vel

    def _fit(self, tr: Track) -> NDArray[np.float64]:
        if len(tr.times) < self.min_samples:
            return np.zeros(2)
        t = np.asarray(tr.times) - tr.times[-1]
        p = np.stack(tr.positions)
        tc = t - t.mean()
        den = float((tc * tc).sum())
        if den <= 1e-9:
            return np.zeros(2)
        v = (tc[:, None] * (p - p.mean(axis=0))).sum(axis=0) / den
        speed = float(np.hypot(*v))
        if speed < self.min_speed:
            return np.zeros(2)
        return v * min(1.0, self.max_speed / speed)


class ObstacleSource:
    """Builds the DWA's :class:`Scan` from the lidar, the camera or both (``obstacle_source``).

    Args:
        mode: ``"lidar"``, ``"camera"`` or ``"fused"``.
        track: estimate dynamic obstacle velocities with an :class:`ObstacleTracker`.
        spacing: outline point spacing of camera detections, m.
        tracker: tracker parameters.
    """

    def __init__(
        self,
        mode: str = "lidar",
        *,
        track: bool = True,
        spacing: float = 0.1,
        tracker: dict[str, float] | None = None,
    ) -> None:
        if mode not in OBSTACLE_SOURCES:
            raise ConfigError(f"obstacle_source must be one of {OBSTACLE_SOURCES}, got {mode!r}")
        self.mode, self.spacing = mode, spacing
        params: dict[str, Any] = dict(tracker or {})
        self.tracker = ObstacleTracker(**params) if track else None

    def reset(self) -> None:
        """Clears the tracks."""
        if self.tracker is not None:
            self.tracker.reset()

    def scan(
        self,
        observation: dict[str, NDArray[np.floating]],
        pose: NDArray[np.float64],
        angles: NDArray[np.float64],
        max_range: float,
        field_: DistanceField,
        time: float,
    ) -> Scan:
        """The processed scan, with dynamic points (and velocities) from the chosen source."""
        if self.mode == "lidar":
            scan = process_scan(observation["lidar"], angles, pose, max_range, field_)
        else:
            if "detections" not in observation:
                raise ConfigError(
                    f"obstacle_source={self.mode!r} needs camera detections: enable "
                    "perception (env config perception.enabled: true)"
                )
            det = observation["detections"]
            cam = camera_points(det, pose, self.spacing)
            if self.mode == "fused":
                scan = process_scan(observation["lidar"], angles, pose, max_range, field_)
                dyn = np.concatenate([scan.dynamic_points, cam]) if len(cam) else None
            else:  # the floor plan's virtual scan, camera obstacles as circles for clustering
                centres, names = detection_centres(det, pose)
                radii = [0.5 * math.hypot(*CLASS_SHAPES[n]) for n in names]
                circles = np.column_stack([centres, radii]) if names else None
                ranges = virtual_ranges(field_, pose, angles, max_range, circles)
                scan = process_scan(ranges, angles, pose, max_range, field_)
                dyn = cam
            if dyn is not None:
                scan = replace(scan, dynamic_points=dyn)
        if self.tracker is not None:
            vel = self.tracker.update(scan.dynamic_points, time)
            scan = replace(scan, dynamic_velocities=vel)
        return scan
