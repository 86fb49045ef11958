"""Plane geometry shared by the simulator, the planners and the metrics: one home each.

Angles are radians, wrapped to [-π, π); polylines are (n, 2) arrays (an (n, 3) pose array is read
as its (x, y) columns). The path length of docs/algorithms.md §4.2 and the arc-length resampling
that the turn count of §4.3 and the planners' dense paths use are defined here once.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray


def wrap_angle(angle: ArrayLike) -> NDArray[np.float64] | float:
    """Wraps angles to [-π, π).

    Args:
        angle: angle(s) in radians.

    Returns:
        The wrapped angle(s): a float for a scalar input, else an array of the input's shape.
    """
    a = (np.asarray(angle, dtype=np.float64) + math.pi) % (2.0 * math.pi) - math.pi
    return float(a) if a.ndim == 0 else a


def wrap_angles(angle: ArrayLike) -> NDArray[np.float64]:
    """:func:`wrap_angle` that always returns an array (for vectorised callers)."""
    return np.asarray(wrap_angle(angle), dtype=np.float64)


def as_points(points: ArrayLike) -> NDArray[np.float64]:
    """The (x, y) columns of an (n, 2) or (n, 3) array, checked finite.

    Raises:
        ValueError: for another shape, or NaN/inf positions.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 2:
        raise ValueError(f"expected an (n, 2) or (n, 3) array of points, got shape {p.shape}")
    if not np.all(np.isfinite(p[:, :2])):
        raise ValueError("trajectory holds NaN or inf positions; record finite poses only")
    return p[:, :2]


def path_length(points: ArrayLike, scale: float = 1.0) -> float:
    """L = Σ‖p_{k+1} − p_k‖ · scale of a polyline (docs/algorithms.md §4.2).

    Args:
        points: (n, 2|3) world points, or (n, 2) grid cells with ``scale`` the cell size.
        scale: factor applied to the length (metres per cell for cell paths).

    Returns:
        The length; 0 for fewer than two points.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1:  # a flat sequence of (x, y) pairs, or nothing
        p = p.reshape(-1, 2)
    p = as_points(p)
    if len(p) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T)) * scale)


def resample_polyline(points: ArrayLike, spacing: float) -> NDArray[np.float64]:
    """Points every ``spacing`` metres of arc length along a polyline, the end point included.

    Repeated points are dropped first; a polyline of zero length gives its first point.

    Args:
        points: (n, 2|3) polyline.
        spacing: sample spacing, metres (> 0).

    Returns:
        The (m, 2) resampled polyline.
    """
    if not spacing > 0:
        raise ValueError(f"spacing must be positive, got {spacing!r}")
    p = as_points(points)
    if len(p) < 2:
        return p.copy()
    keep = np.concatenate([[True], np.hypot(*np.diff(p, axis=0).T) > 1e-12])
    p = p[keep]
    if len(p) < 2:
        return p[:1].copy()
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    targets = np.arange(0.0, s[-1], spacing)
    if s[-1] - targets[-1] > 1e-9:
        targets = np.append(targets, s[-1])
    return np.stack([np.interp(targets, s, p[:, 0]), np.interp(targets, s, p[:, 1])], axis=1)
