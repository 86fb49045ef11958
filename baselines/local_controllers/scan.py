"""Lidar scan processing for the local planners (docs/algorithms.md §3.1, eq 19 inputs).

A planner sees only its own pose, the static floor plan and its lidar ranges. This module turns
one scan into what the local controllers need:

1. world-frame obstacle points (max-range rays dropped);
2. a static/dynamic split: a hit whose static clearance (the floor plan's distance field) is about
   zero lies on a shelf or wall, anything else is a robot, worker or cart;
3. obstacles as clusters of consecutive hits (a new cluster where the range jumps by more than
   0.3 m), each with the range ``D_i`` and bearing ``θ_i`` of its nearest point (eq 19), and an
   identity that persists across steps: the connected-component id of the shelf block for static
   clusters (from the floor plan only) and a quantised world position for dynamic ones.

:func:`synthetic_scan` is a reference ray caster (grid + circles) used by tests and benchmarks
while no simulator is attached; planners never call it.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from acodwa_env.errors import ConfigError
from acodwa_env.geometry import wrap_angles
from acodwa_env.grid import DistanceField, OccupancyGrid

_FIELD_CACHE: weakref.WeakKeyDictionary[OccupancyGrid, dict[tuple[float, bool], DistanceField]] = (
    weakref.WeakKeyDictionary()
)
_LABEL_CACHE: weakref.WeakKeyDictionary[OccupancyGrid, NDArray[np.int32]] = (
    weakref.WeakKeyDictionary()
)


def static_distance_field(
    grid: OccupancyGrid, resolution: float = 0.05, *, signed: bool = False
) -> DistanceField:
    """The floor plan's clearance field, built once per grid object and then reused.

    Several robots of one episode share the layout; the cache is keyed weakly by the grid object,
    so it never outlives the layout and holds no configuration.

    Args:
        grid: the static occupancy grid.
        resolution: field sample spacing in metres.
        signed: the signed field (minus the depth inside shelves, a 1 m wall band around the
            map; :meth:`acodwa_env.grid.OccupancyGrid.signed_distance_field`), in which a
            footprint probe inside a shelf measures how deep it is instead of reading 0.

    Returns:
        The cached :class:`acodwa_env.grid.DistanceField`.
    """
    per_grid = _FIELD_CACHE.setdefault(grid, {})
    key = (resolution, signed)
    if key not in per_grid:
        build = grid.signed_distance_field if signed else grid.distance_field
        per_grid[key] = build(resolution)
    return per_grid[key]


def shelf_block_labels(grid: OccupancyGrid) -> NDArray[np.int32]:
    """Connected components (8-connected) of the occupied cells: one id per shelf block.

    Args:
        grid: the static occupancy grid.

    Returns:
        int32 array (height, width): 0 on free cells, 1..n on occupied cells.
    """
    if grid not in _LABEL_CACHE:
        labels, _ = ndimage.label(grid.occupied, structure=np.ones((3, 3), dtype=bool))
        _LABEL_CACHE[grid] = labels.astype(np.int32)
    return _LABEL_CACHE[grid]


@dataclass(frozen=True)
class Scan:
    """One processed lidar scan.

    Attributes:
        pose: robot pose (x, y, theta) the scan was taken from.
        ranges: (n_rays,) measured ranges, metres.
        angles: (n_rays,) ray angles in the robot frame, rad.
        hit: (n_rays,) True where the ray hit something (range < max_range - margin).
        points: (n_hits, 2) world-frame hit points.
        static: (n_hits,) True where the point lies on the static map.
        dynamic_points: (n_dyn, 2) world-frame points that are not on the static map (lidar,
            camera, or both; see :mod:`baselines.local_controllers.obstacles`).
        dynamic_velocities: (n_dyn, 2) estimated velocity of each dynamic point (the obstacle
            tracker's), or None (treated as standing still).
    """

    pose: tuple[float, float, float]
    ranges: NDArray[np.float64]
    angles: NDArray[np.float64]
    hit: NDArray[np.bool_]
    points: NDArray[np.float64]
    static: NDArray[np.bool_]
    dynamic_points: NDArray[np.float64]
    dynamic_velocities: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class Obstacle:
    """A cluster of consecutive lidar hits (one obstacle of eq 19).

    Attributes:
        distance: D_i, range to the nearest point of the cluster, metres.
        bearing: θ_i, robot-frame bearing of that point, rad.
        point: world position of the nearest point, metres.
        static: whether the cluster lies on the static map.
        identity: persistent key (``("shelf", id)``, ``("wall", 0)`` or ``("dyn", qx, qy)``).
        rays: indices of the rays in the cluster.
    """

    distance: float
    bearing: float
    point: NDArray[np.float64]
    static: bool
    identity: tuple[object, ...]
    rays: NDArray[np.int64]


def process_scan(
    ranges: ArrayLike,
    angles: ArrayLike,
    pose: ArrayLike,
    max_range: float,
    field: DistanceField,
    *,
    static_tolerance: float = 0.15,
    range_margin: float = 1e-3,
) -> Scan:
    """Projects a scan into the world and splits static from dynamic hits.

    Args:
        ranges: (n_rays,) ranges in metres.
        angles: (n_rays,) robot-frame ray angles, rad.
        pose: robot pose (x, y, theta).
        max_range: the lidar's maximum range; rays at it (minus ``range_margin``) are dropped.
        field: static clearance field of the floor plan.
        static_tolerance: a hit whose static clearance is below this lies on the map, metres.
        range_margin: rays within this of ``max_range`` count as "no return", metres.

    Returns:
        The processed :class:`Scan`.

    Raises:
        ValueError: on mismatched shapes or non-finite ranges.
    """
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    a = np.asarray(angles, dtype=np.float64).reshape(-1)
    if r.shape != a.shape:
        raise ValueError(
            f"lidar has {r.size} ranges but {a.size} ray angles; pass context.ray_angles"
        )
    if not np.all(np.isfinite(r)):
        raise ValueError("lidar ranges contain NaN or inf; clean the observation first")
    x, y, th = (float(v) for v in np.asarray(pose, dtype=np.float64).reshape(3))
    hit = r < max_range - range_margin
    wa = th + a[hit]
    pts = np.stack([x + r[hit] * np.cos(wa), y + r[hit] * np.sin(wa)], axis=1)
    static = field.query(pts[:, 0], pts[:, 1]) < static_tolerance
    return Scan((x, y, th), r, a, hit, pts, static, pts[~static])


def _identity(
    point: NDArray[np.float64], direction: float, static: bool, grid: OccupancyGrid, q: float
) -> tuple[object, ...]:
    if not static:
        return ("dyn", round(point[0] / q), round(point[1] / q))
    # Step a little along the ray into the obstacle to find the block the hit belongs to.
    probe = point + 0.5 * grid.resolution * np.array([math.cos(direction), math.sin(direction)])
    cell = grid.world_to_cell(float(probe[0]), float(probe[1]))
    if not grid.in_bounds(cell):
        return ("wall", 0)
    label = int(shelf_block_labels(grid)[cell[1], cell[0]])
    if label == 0:  # grazing hit: take the nearest occupied neighbour's block
        cx, cy = cell
        lab = shelf_block_labels(grid)
        win = lab[max(cy - 1, 0) : cy + 2, max(cx - 1, 0) : cx + 2]
        nz = win[win > 0]
        return ("shelf", int(nz[0])) if nz.size else ("wall", 0)
    return ("shelf", label)


def cluster_obstacles(
    scan: Scan,
    grid: OccupancyGrid,
    *,
    jump: float = 0.3,
    sensing_range: float = 3.0,
    fov: float = math.pi,
    dynamic_quantum: float = 1.0,
    merge_same_block: bool = True,
    backend: str = "numba",
) -> list[Obstacle]:
    """Clusters consecutive hits into obstacles (docs/algorithms.md §3.1, inputs of eq 19).

    Rays are taken in angle order inside ``±fov/2`` and ``sensing_range``. A new cluster starts at
    a ray without a return, where the range jumps by more than ``jump``, or where the hit changes
    between static and dynamic. With a coarse lidar a shelf face seen at grazing incidence jumps
    by more than 0.3 m between rays; consecutive static clusters on the same shelf block are then
    merged again (``merge_same_block``) because the floor plan says they are one obstacle.
    A full 360° scan whose first and last clusters touch is closed into a ring.

    Args:
        scan: the processed scan.
        grid: the static floor plan (for shelf-block identities).
        jump: range discontinuity that separates two obstacles, metres.
        sensing_range: hits farther than this are ignored, metres.
        fov: angular window centred on the heading, rad.
        dynamic_quantum: grid step of the quantised position used as a dynamic identity, metres.
        merge_same_block: merge adjacent static clusters of the same shelf block.
        backend: ``"numba"`` (a compiled kernel, the default) or ``"python"`` (the readable
            reference; ``tests/test_aco_weights.py`` checks that both give the same obstacles).

    Returns:
        The obstacles ordered by bearing (counter-clockwise from ``-fov/2``).
    """
    if jump <= 0 or sensing_range <= 0 or fov <= 0:
        raise ConfigError(
            f"jump, sensing_range and fov must be > 0, got {jump}, {sensing_range}, {fov}"
        )
    if backend == "numba":
        return _cluster_numba(scan, grid, jump, sensing_range, fov, dynamic_quantum,
                              merge_same_block)  # fmt: skip
    if backend != "python":
        raise ConfigError(f"backend must be 'numba' or 'python', got {backend!r}")
    ang = np.asarray(scan.angles)
    wrapped = wrap_angles(ang)
    order = np.argsort(wrapped, kind="stable")
    inside = np.abs(wrapped[order]) <= 0.5 * fov + 1e-9
    order = order[inside]
    rng = scan.ranges[order]
    ok = scan.hit[order] & (rng <= sensing_range)
    # index of each ray's point in scan.points (only for hits)
    point_idx = np.cumsum(scan.hit) - 1
    stat = np.zeros(order.size, dtype=bool)
    stat[ok] = scan.static[point_idx[order[ok]]]

    # a cluster breaks at a ray without a return, a range jump or a static/dynamic change
    idx = np.flatnonzero(ok)
    if idx.size:
        brk = (np.diff(idx) > 1) | (np.abs(np.diff(rng[idx])) > jump) | (np.diff(stat[idx]) != 0)
        groups = [g.tolist() for g in np.split(idx, np.flatnonzero(brk) + 1)]
    else:
        groups = []
    full_ring = fov >= 2 * math.pi - 1e-6 and order.size == scan.ranges.size
    if full_ring and len(groups) > 1 and groups[0][0] == 0 and groups[-1][-1] == order.size - 1:
        a, b = groups[-1][-1], groups[0][0]
        if abs(rng[a] - rng[b]) <= jump and stat[a] == stat[b]:
            groups[0] = groups.pop() + groups[0]

    th = scan.pose[2]
    obstacles: list[Obstacle] = []
    for g in groups:
        gi = np.asarray(g)
        k = int(gi[np.argmin(rng[gi])])
        ray = int(order[k])
        bearing = float(wrapped[ray])
        p = scan.points[point_idx[ray]]
        ident = _identity(p, th + bearing, bool(stat[k]), grid, dynamic_quantum)
        obstacle = Obstacle(float(scan.ranges[ray]), bearing, p, bool(stat[k]), ident, order[gi])
        _append(obstacles, obstacle, merge_same_block)
    return obstacles


def _append(obstacles: list[Obstacle], new: Obstacle, merge_same_block: bool) -> None:
    """Appends ``new``, or merges it into the previous cluster of the same shelf block."""
    prev = obstacles[-1] if obstacles else None
    if (
        merge_same_block
        and prev is not None
        and prev.static
        and new.static
        and prev.identity == new.identity
        and new.identity[0] == "shelf"
    ):
        obstacles.pop()
        rays = np.concatenate([prev.rays, new.rays])
        near = prev if prev.distance <= new.distance else new
        merged = Obstacle(near.distance, near.bearing, near.point, True, new.identity, rays)
        obstacles.append(merged)
        return
    obstacles.append(new)


@njit(cache=True)
def _cluster_kernel(  # pragma: no cover - compiled
    order, ranges, hit, static_pts, sensing_range, jump, full_ring, px, py, th, wrapped,
    labels, ox, oy, res, q,
):  # fmt: skip
    # Groups of consecutive rays (positions in ``order``) as in the Python reference, the
    # nearest ray of each, and its identity code: kind 0 dynamic (a, b = quantised x, y),
    # 1 wall, 2 shelf (a = block label), 3 grazing shelf hit (resolved in Python).
    n = order.size
    pidx = np.empty(ranges.size, dtype=np.int64)
    c = -1
    for i in range(ranges.size):
        if hit[i]:
            c += 1
        pidx[i] = c
    ok = np.zeros(n, dtype=np.bool_)
    stat = np.zeros(n, dtype=np.bool_)
    rng = np.empty(n)
    for k in range(n):
        r = order[k]
        rng[k] = ranges[r]
        if hit[r] and ranges[r] <= sensing_range:
            ok[k] = True
            stat[k] = static_pts[pidx[r]]
    gs = np.empty(n, dtype=np.int64)  # group start/end positions (inclusive), in order
    ge = np.empty(n, dtype=np.int64)
    ng = 0
    prev = -2
    for k in range(n):
        if not ok[k]:
            continue
        if ng == 0 or k - prev > 1 or abs(rng[k] - rng[prev]) > jump or stat[k] != stat[prev]:
            gs[ng] = k
            ng += 1
        ge[ng - 1] = k
        prev = k
    wrap = False
    if full_ring and ng > 1 and gs[0] == 0 and ge[ng - 1] == n - 1:
        a, b = n - 1, 0
        if abs(rng[a] - rng[b]) <= jump and stat[a] == stat[b]:
            wrap = True
    nearest = np.empty(ng, dtype=np.int64)
    kind = np.empty(ng, dtype=np.int64)
    ia = np.zeros(ng, dtype=np.int64)
    ib = np.zeros(ng, dtype=np.int64)
    h, w = labels.shape
    for g in range(ng):
        best = -1
        if wrap and g == 0:  # the last group comes first: [gs[ng-1]..n-1] + [0..ge[0]]
            for k in range(gs[ng - 1], n):
                if best < 0 or rng[k] < rng[best]:
                    best = k
        if not (wrap and g == ng - 1):
            for k in range(gs[g], ge[g] + 1):
                if best < 0 or rng[k] < rng[best]:
                    best = k
        nearest[g] = best
        r = order[max(best, 0)]
        x, y = px[pidx[r]], py[pidx[r]]
        if not stat[max(best, 0)]:
            kind[g] = 0
            ia[g] = round(x / q)
            ib[g] = round(y / q)
            continue
        d = th + wrapped[r]
        cx = math.floor((x + 0.5 * res * math.cos(d) - ox) / res)
        cy = math.floor((y + 0.5 * res * math.sin(d) - oy) / res)
        if cx < 0 or cy < 0 or cx >= w or cy >= h:
            kind[g] = 1
        elif labels[cy, cx] > 0:
            kind[g] = 2
            ia[g] = labels[cy, cx]
        else:
            kind[g] = 3
    return gs[:ng], ge[:ng], nearest, kind, ia, ib, wrap, stat, pidx


_ORDER_CACHE: dict[tuple[bytes, float], tuple[NDArray[np.float64], NDArray[np.int64]]] = {}


def _ray_order(
    angles: NDArray[np.float64], fov: float
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Wrapped ray angles and the angle order of the rays inside ``±fov/2``.

    Cached by the angles' bytes: a lidar's ray angles do not change between scans.
    """
    key = (angles.tobytes(), float(fov))
    hit = _ORDER_CACHE.get(key)
    if hit is None:
        wrapped = wrap_angles(angles)
        order = np.argsort(wrapped, kind="stable")
        order = order[np.abs(wrapped[order]) <= 0.5 * fov + 1e-9]
        if len(_ORDER_CACHE) > 64:
            _ORDER_CACHE.clear()
        hit = _ORDER_CACHE[key] = (wrapped, order)
    return hit


def _cluster_numba(
    scan: Scan,
    grid: OccupancyGrid,
    jump: float,
    sensing_range: float,
    fov: float,
    q: float,
    merge_same_block: bool,
) -> list[Obstacle]:
    """:func:`cluster_obstacles` with its loops in :func:`_cluster_kernel`."""
    ang = np.ascontiguousarray(scan.angles, dtype=np.float64)
    wrapped, order = _ray_order(ang, fov)
    full_ring = fov >= 2 * math.pi - 1e-6 and order.size == scan.ranges.size
    pts = np.asarray(scan.points, dtype=np.float64).reshape(-1, 2)
    th = float(scan.pose[2])
    gs, ge, nearest, kind, ia, ib, wrap, stat, pidx = _cluster_kernel(
        order, np.ascontiguousarray(scan.ranges, dtype=np.float64),
        np.ascontiguousarray(scan.hit), np.ascontiguousarray(scan.static),
        float(sensing_range), float(jump), full_ring, np.ascontiguousarray(pts[:, 0]),
        np.ascontiguousarray(pts[:, 1]), th, wrapped, shelf_block_labels(grid),
        float(grid.origin[0]), float(grid.origin[1]), float(grid.resolution), float(q),
    )  # fmt: skip
    ng = len(gs)
    obstacles: list[Obstacle] = []
    for g in range(ng - 1 if wrap else ng):
        if wrap and g == 0:
            gi = np.concatenate([np.arange(gs[-1], order.size), np.arange(0, ge[0] + 1)])
        else:
            gi = np.arange(gs[g], ge[g] + 1)
        k = int(nearest[g])
        ray = int(order[k])
        d = float(scan.ranges[ray])
        bearing = float(wrapped[ray])
        p = pts[pidx[ray]]
        code = int(kind[g])
        if code == 0:
            ident: tuple[object, ...] = ("dyn", int(ia[g]), int(ib[g]))
        elif code == 1:
            ident = ("wall", 0)
        elif code == 2:
            ident = ("shelf", int(ia[g]))
        else:
            ident = _identity(p, th + bearing, True, grid, q)
        _append(obstacles, Obstacle(d, bearing, p, bool(stat[k]), ident, order[gi]),
                merge_same_block)  # fmt: skip
    return obstacles


def synthetic_scan(
    grid: OccupancyGrid,
    pose: ArrayLike,
    angles: ArrayLike,
    max_range: float,
    circles: ArrayLike | None = None,
    *,
    step: float = 0.01,
) -> NDArray[np.float64]:
    """Reference lidar for tests and benchmarks: rays against grid cells and circles.

    Grid cells are marched at ``step`` (accuracy ±step; the map boundary counts as a wall) and
    circles ``(cx, cy, radius)`` are intersected analytically. Planners never call this.

    Args:
        grid: the occupancy grid.
        pose: sensor pose (x, y, theta).
        angles: robot-frame ray angles, rad.
        max_range: maximum range, metres.
        circles: optional (n, 3) array of circular obstacles.
        step: marching step, metres.

    Returns:
        (n_rays,) ranges clipped to ``max_range``.
    """
    x, y, th = (float(v) for v in np.asarray(pose, dtype=np.float64).reshape(3))
    a = th + np.asarray(angles, dtype=np.float64)
    s = np.arange(step, max_range + step, step)
    px = x + np.cos(a)[:, None] * s[None, :]
    py = y + np.sin(a)[:, None] * s[None, :]
    ox, oy = grid.origin
    ix = np.floor((px - ox) / grid.resolution).astype(np.int64)
    iy = np.floor((py - oy) / grid.resolution).astype(np.int64)
    inside = (ix >= 0) & (ix < grid.width) & (iy >= 0) & (iy < grid.height)
    blocked = ~inside
    blocked[inside] = grid.occupied[iy[inside], ix[inside]]
    first = np.where(blocked.any(axis=1), blocked.argmax(axis=1), s.size)
    out = np.where(first < s.size, s[np.minimum(first, s.size - 1)] - 0.5 * step, max_range)
    if circles is not None:
        c = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
        dx, dy = np.cos(a)[:, None], np.sin(a)[:, None]
        fx, fy = x - c[None, :, 0], y - c[None, :, 1]
        b = fx * dx + fy * dy
        disc = b**2 - (fx**2 + fy**2 - c[None, :, 2] ** 2)
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        t = np.where((disc >= 0) & (t >= 0), t, np.inf)
        out = np.minimum(out, t.min(axis=1))
    return np.minimum(out, max_range)
