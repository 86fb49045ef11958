"""Grid path post-processing: length, turns, pruning, eq (10) node adjustment, smoothing.

The paper first draws a straight initial path L0 from the robot to the target (eq 9),

    L0:  y = (y_m − y_r) / (x_m − x_r) · (x − x_r) + y_r,

then shifts every node whose distance to an obstacle is below a threshold by (Δx, Δy) (eq 10),

    x_r'(t) = x_r(t) + Δx,   y_r'(t) = y_r(t) + Δy,   (x_r(t), y_r(t)) ∈ L0,

and finally smooths the adjusted path. In this project the ACO (or GA, A*) global path replaces
the straight line of eq (9) (docs/algorithms.md §0). Eq (10) leaves Δ open; we take it along the
gradient of the static clearance field (the direction that increases clearance fastest), of size
``threshold − clearance`` capped at ``max_shift``, and accept a shift only if the node's
clearance grows and both adjacent segments stay at least as clear as before. Smoothing is
Chaikin's corner cutting (Chaikin 1974) with a per-corner fallback: a cut that would bring the
polyline closer to a shelf than the corner it replaces (or than ``min_clearance``) is not made,
so the smoothed polyline is never less clear than its input.

All functions are pure: they take arrays and return new arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from acodwa_env.errors import ConfigError, PlanningError
from acodwa_env.geometry import resample_polyline, wrap_angles
from acodwa_env.grid import DistanceField, OccupancyGrid


def total_turning_angle(points: ArrayLike) -> float:
    """Σ |Δψ| over the interior vertices of a polyline, radians (docs/algorithms.md §4.3)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    d = np.diff(p, axis=0)
    d = d[np.hypot(d[:, 0], d[:, 1]) > 1e-12]
    if len(d) < 2:
        return 0.0
    psi = np.arctan2(d[:, 1], d[:, 0])
    dpsi = wrap_angles(np.diff(psi))
    return float(np.abs(dpsi).sum())


def validate_grid_path(
    grid: OccupancyGrid, cells: ArrayLike, *, allow_corner_cutting: bool = False
) -> None:
    """Checks that a path is a chain of free, 8-adjacent cells without corner cutting.

    Args:
        grid: the occupancy grid.
        cells: (n, 2) cells.
        allow_corner_cutting: accept diagonal moves past a blocked orthogonal cell.

    Raises:
        PlanningError: naming the first offending cell or move.
    """
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(c) == 0:
        raise PlanningError("empty path: a path needs at least its start cell")
    for k, (ix, iy) in enumerate(c.tolist()):
        cell = (int(ix), int(iy))
        if not grid.is_free(cell):
            raise PlanningError(f"path node {k} {cell} is blocked or outside the grid")
    for k in range(len(c) - 1):
        (x0, y0), (x1, y1) = c[k].tolist(), c[k + 1].tolist()
        dx, dy = x1 - x0, y1 - y0
        if max(abs(dx), abs(dy)) != 1:
            raise PlanningError(f"path move {k} {(x0, y0)}->{(x1, y1)} is not an 8-neighbour step")
        corner_free = grid.is_free((x0 + dx, y0)) and grid.is_free((x0, y0 + dy))
        if dx and dy and not allow_corner_cutting and not corner_free:
            raise PlanningError(f"path move {k} {(x0, y0)}->{(x1, y1)} cuts a corner")


def segment_clearance(
    field: DistanceField, a: ArrayLike, b: ArrayLike, step: float | None = None
) -> float:
    """Minimum static clearance along the segment a→b (metres), sampled every ``step``.

    Args:
        field: the grid's distance field.
        a: segment start, world (x, y).
        b: segment end, world (x, y).
        step: sampling step in metres (default: half the field resolution).

    Returns:
        The smallest clearance over the samples (0 outside the map).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    step = field.resolution * 0.5 if step is None else step
    n = max(2, math.ceil(float(np.hypot(*(b - a))) / step) + 1)
    s = np.linspace(0.0, 1.0, n)[:, None]
    q = a + s * (b - a)
    return float(field.query(q[:, 0], q[:, 1]).min())


def prune_line_of_sight(
    points: ArrayLike, field: DistanceField, *, margin: float = 0.25
) -> NDArray[np.float64]:
    """Drops waypoints that the previous kept waypoint can see (greedy "triangular pruning").

    Args:
        points: (n, 2) world polyline (e.g. ``PlanResult.points``).
        field: static distance field.
        margin: a shortcut is taken only if its clearance is at least ``margin`` metres.

    Returns:
        The pruned polyline (first and last points kept).
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) <= 2:
        return p.copy()
    keep = [0]
    i = 0
    while i < len(p) - 1:
        j = len(p) - 1
        while j > i + 1 and segment_clearance(field, p[i], p[j]) < margin:
            j -= 1
        keep.append(j)
        i = j
    return p[keep]


def _clearance_gradient(field: DistanceField, p: NDArray[np.float64]) -> NDArray[np.float64]:
    h = field.resolution
    x, y = p
    q = field.query(np.array([x + h, x - h, x, x]), np.array([y, y, y + h, y - h]))
    g = np.array([q[0] - q[1], q[2] - q[3]], dtype=np.float64) / (2 * h)
    n = float(np.hypot(*g))
    return g / n if n > 1e-9 else np.zeros(2)


def adjust_nodes(
    points: ArrayLike,
    field: DistanceField,
    *,
    threshold: float = 0.6,
    max_shift: float = 0.3,
    n_passes: int = 3,
) -> NDArray[np.float64]:
    """Eq (10): shifts interior nodes whose clearance is below ``threshold`` away from shelves.

    Each pass moves node k by (Δx, Δy) = s·∇c/‖∇c‖ with s = min(threshold − c(p_k), max_shift),
    where c is the clearance field. The shift is kept only if c(p_k') > c(p_k) and both segments
    p_{k−1}→p_k' and p_k'→p_{k+1} are at least as clear as the segments they replace, so the
    adjusted path is never less clear than the input. Start and goal do not move.

    Args:
        points: (n, 2) world polyline.
        field: static distance field (``grid.distance_field()``).
        threshold: clearance below which a node is adjusted, metres.
        max_shift: largest shift of one node in one pass, metres.
        n_passes: number of passes over the nodes.

    Returns:
        The adjusted polyline (same number of points).

    Raises:
        ConfigError: for a negative threshold or shift, or ``n_passes < 0``.
    """
    if threshold < 0 or max_shift < 0 or n_passes < 0:
        raise ConfigError(
            f"adjust_nodes needs threshold >= 0, max_shift >= 0 and n_passes >= 0, got "
            f"{threshold!r}, {max_shift!r}, {n_passes!r}"
        )
    p = np.array(points, dtype=np.float64).reshape(-1, 2)
    for _ in range(n_passes):
        moved = False
        for k in range(1, len(p) - 1):
            c = float(field.query(p[k, 0], p[k, 1]))
            if c >= threshold:
                continue
            g = _clearance_gradient(field, p[k])
            if not g.any():
                continue
            q = p[k] + min(threshold - c, max_shift) * g
            if float(field.query(q[0], q[1])) <= c:
                continue
            before = min(
                segment_clearance(field, p[k - 1], p[k]), segment_clearance(field, p[k], p[k + 1])
            )
            after = min(
                segment_clearance(field, p[k - 1], q), segment_clearance(field, q, p[k + 1])
            )
            if after + 1e-9 >= before:
                p[k] = q
                moved = True
        if not moved:
            break
    return p


def smooth_chaikin(
    points: ArrayLike,
    field: DistanceField,
    *,
    n_iterations: int = 3,
    min_clearance: float = 0.3,
    spacing: float | None = 0.1,
) -> NDArray[np.float64]:
    """Smooths a polyline by Chaikin corner cutting, never reducing its clearance.

    Per iteration each corner p_k is replaced by the cut R_{k−1}→Q_k, with
    Q_k = ¾p_k + ¼p_{k+1} and R_{k−1} = ¼p_{k−1} + ¾p_k. If the cut segment is less clear than
    min(``min_clearance``, the clearance of the two segments around p_k), the corner is kept
    (the unsmoothed geometry), so the result stays collision-free whenever the input is. This is
    the "adjusted path is subjected to smoothing" step after eq (10).

    Args:
        points: (n, 2) world polyline.
        field: static distance field.
        n_iterations: Chaikin iterations.
        min_clearance: clearance a cut must keep (or match the corner it replaces), metres.
        spacing: if given, resample the result by arc length every ``spacing`` metres.

    Returns:
        The smoothed dense polyline, same start and end points.

    Raises:
        ConfigError: for a negative iteration count or a non-positive spacing.
    """
    if n_iterations < 0 or (spacing is not None and not spacing > 0):
        raise ConfigError(
            f"smooth_chaikin needs n_iterations >= 0 and spacing > 0, got {n_iterations!r}, "
            f"{spacing!r}"
        )
    p = np.array(points, dtype=np.float64).reshape(-1, 2)
    for _ in range(n_iterations):
        if len(p) < 3:
            break
        out = [p[0]]
        for k in range(1, len(p) - 1):
            r = 0.25 * p[k - 1] + 0.75 * p[k]
            q = 0.75 * p[k] + 0.25 * p[k + 1]
            around = min(segment_clearance(field, r, p[k]), segment_clearance(field, p[k], q))
            if segment_clearance(field, r, q) + 1e-9 >= min(min_clearance, around):
                out.extend([r, q])
            else:
                out.extend([r, p[k], q])
        out.append(p[-1])
        p = np.asarray(out)
    return resample_polyline(p, spacing) if spacing is not None else p


def postprocess_path(
    grid: OccupancyGrid,
    cells: ArrayLike,
    *,
    prune: bool = False,
    adjust_threshold: float = 0.6,
    smooth_iterations: int = 3,
    spacing: float = 0.1,
    field: DistanceField | None = None,
) -> NDArray[np.float64]:
    """Grid path → dense world polyline: optional pruning, eq (10) adjustment, smoothing.

    Args:
        grid: the occupancy grid the path was planned on.
        cells: (n, 2) grid path.
        prune: drop line-of-sight-redundant waypoints first.
        adjust_threshold: eq (10) clearance threshold, metres (0 disables the adjustment).
        smooth_iterations: Chaikin iterations (0 disables smoothing).
        spacing: arc-length spacing of the output, metres.
        field: precomputed ``grid.distance_field()`` (built if omitted).

    Returns:
        The (m, 2) world polyline from the start cell centre to the goal cell centre.
    """
    field = grid.distance_field() if field is None else field
    pts = grid.cells_to_world(cells)
    if prune:
        pts = prune_line_of_sight(pts, field, margin=0.25 * grid.resolution)
    if adjust_threshold > 0:
        pts = adjust_nodes(pts, field, threshold=adjust_threshold, max_shift=0.3 * grid.resolution)
    return smooth_chaikin(
        pts,
        field,
        n_iterations=smooth_iterations,
        min_clearance=0.3 * grid.resolution,
        spacing=spacing,
    )
