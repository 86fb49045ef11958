"""Planar lidar and footprint clearance, as compiled kernels over all robots at once.

Static shelves are exactly the occupied grid cells, so a ray against the shelves is a grid
traversal (Amanatides & Woo 1987) that stops at the first occupied cell or the map edge. Moving
bodies (robots, carts: oriented boxes; workers: circles) are intersected analytically. Lidar is
the dominant cost of a step (floors in ``docs/performance.md``): pymunk's per-ray
``segment_query_first`` costs about 3 us a ray, these kernels a few tens of nanoseconds (see
``docs/performance.md``). :func:`raycast_reference` is the slow, obviously-correct version the
tests compare against.

Dynamic bodies are rows ``(x, y, theta, half_length, half_width, kind, owner)`` with kind 0 for
a box and 1 for a circle of radius ``half_length``; ``owner`` is the robot index a body belongs
to (that robot's rays ignore it) or -1.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import NDArray

_INF = 1e30


@nb.njit(cache=True, inline="always")
def _ray_grid(ox, oy, dx, dy, max_range, occ, res, gx0, gy0):
    h, w = occ.shape
    fx = (ox - gx0) / res
    fy = (oy - gy0) / res
    ix = math.floor(fx)
    iy = math.floor(fy)
    if ix < 0 or iy < 0 or ix >= w or iy >= h or occ[iy, ix]:
        return 0.0
    step_x = 1 if dx > 0 else -1
    step_y = 1 if dy > 0 else -1
    if dx != 0.0:
        next_x = (ix + (1 if dx > 0 else 0)) * res + gx0
        t_max_x = (next_x - ox) / dx
        t_delta_x = res / abs(dx)
    else:
        t_max_x = _INF
        t_delta_x = _INF
    if dy != 0.0:
        next_y = (iy + (1 if dy > 0 else 0)) * res + gy0
        t_max_y = (next_y - oy) / dy
        t_delta_y = res / abs(dy)
    else:
        t_max_y = _INF
        t_delta_y = _INF
    while True:
        if t_max_x < t_max_y:
            t = t_max_x
            if t > max_range:
                return max_range
            ix += step_x
            t_max_x += t_delta_x
        else:
            t = t_max_y
            if t > max_range:
                return max_range
            iy += step_y
            t_max_y += t_delta_y
        if ix < 0 or iy < 0 or ix >= w or iy >= h or occ[iy, ix]:
            return t


@nb.njit(cache=True, inline="always")
def _ray_box(ox, oy, dx, dy, bx, by, bt, hl, hw):
    # ray in the box frame, slab test; returns the entry distance or +inf
    c = math.cos(bt)
    s = math.sin(bt)
    px = (ox - bx) * c + (oy - by) * s
    py = -(ox - bx) * s + (oy - by) * c
    qx = dx * c + dy * s
    qy = -dx * s + dy * c
    t0 = -_INF
    t1 = _INF
    if abs(qx) < 1e-12:
        if px < -hl or px > hl:
            return _INF
    else:
        a = (-hl - px) / qx
        b = (hl - px) / qx
        if a > b:
            a, b = b, a
        t0 = max(t0, a)
        t1 = min(t1, b)
    if abs(qy) < 1e-12:
        if py < -hw or py > hw:
            return _INF
    else:
        a = (-hw - py) / qy
        b = (hw - py) / qy
        if a > b:
            a, b = b, a
        t0 = max(t0, a)
        t1 = min(t1, b)
    if t1 < max(t0, 0.0):
        return _INF
    return max(t0, 0.0)


@nb.njit(cache=True, inline="always")
def _ray_circle(ox, oy, dx, dy, cx, cy, r):
    fx = ox - cx
    fy = oy - cy
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - r * r
    if c <= 0.0:
        return 0.0
    disc = b * b - c
    if disc < 0.0:
        return _INF
    t = -b - math.sqrt(disc)
    return t if t >= 0.0 else _INF


@nb.njit(cache=True, inline="always")
def _scan_robot(out, i, owner, pose, angles, max_range, occ, res, gx0, gy0, bodies, j0, j1):
    # the rays of the robot at row ``i`` of ``out`` against the grid and bodies[j0:j1]
    k = angles.shape[0]
    ox = pose[0]
    oy = pose[1]
    # bodies within reach of this robot
    near = np.empty(j1 - j0, dtype=np.int64)
    n_near = 0
    for j in range(j0, j1):
        if int(bodies[j, 6]) == owner:
            continue
        reach = max_range + math.hypot(bodies[j, 3], bodies[j, 4])
        if abs(bodies[j, 0] - ox) <= reach and abs(bodies[j, 1] - oy) <= reach:
            near[n_near] = j
            n_near += 1
    for r in range(k):
        a = pose[2] + angles[r]
        dx = math.cos(a)
        dy = math.sin(a)
        t = _ray_grid(ox, oy, dx, dy, max_range, occ, res, gx0, gy0)
        for q in range(n_near):
            j = near[q]
            # bounding-circle reject: behind the origin, beyond the current hit, or off-line
            rx = bodies[j, 0] - ox
            ry = bodies[j, 1] - oy
            rad = math.hypot(bodies[j, 3], bodies[j, 4])
            along = rx * dx + ry * dy
            if along < -rad or along - rad > t:
                continue
            perp = rx * dy - ry * dx
            if perp * perp > rad * rad:
                continue
            if bodies[j, 5] == 0.0:
                tb = _ray_box(
                    ox, oy, dx, dy, bodies[j, 0], bodies[j, 1], bodies[j, 2],
                    bodies[j, 3], bodies[j, 4],
                )  # fmt: skip
            else:
                tb = _ray_circle(ox, oy, dx, dy, bodies[j, 0], bodies[j, 1], bodies[j, 3])
            t = min(t, tb)
        out[i, r] = min(t, max_range)


@nb.njit(cache=True)
def raycast(
    poses: NDArray[np.float64],
    active: NDArray[np.bool_],
    angles: NDArray[np.float64],
    max_range: float,
    occ: NDArray[np.bool_],
    res: float,
    gx0: float,
    gy0: float,
    bodies: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Casts every robot's rays against the grid and the moving bodies.

    Args:
        poses: (n, 3) robot poses (x, y, theta).
        active: (n,) which robots need a scan (others get max range).
        angles: (n_rays,) ray angles in the robot frame, rad.
        max_range: maximum range, m.
        occ: occupancy grid ``[iy, ix]``.
        res: cell size, m.
        gx0: grid origin x, m.
        gy0: grid origin y, m.
        bodies: (m, 7) moving bodies (see module docstring).

    Returns:
        (n, n_rays) ranges in metres, in [0, max_range].
    """
    n = poses.shape[0]
    out = np.full((n, angles.shape[0]), max_range)
    m = bodies.shape[0]
    for i in range(n):
        if active[i]:
            _scan_robot(out, i, i, poses[i], angles, max_range, occ, res, gx0, gy0, bodies, 0, m)
    return out


@nb.njit(cache=True)
def raycast_batch(
    poses: NDArray[np.float64],
    active: NDArray[np.bool_],
    n_robots: int,
    angles: NDArray[np.float64],
    max_range: float,
    occ: NDArray[np.bool_],
    res: float,
    gx0: float,
    gy0: float,
    bodies: NDArray[np.float64],
    body_start: NDArray[np.int64],
) -> NDArray[np.float64]:
    """:func:`raycast` over K copies of one floor plan in one call (the vector env's lidar).

    Robot row ``i`` belongs to copy ``i // n_robots`` and sees only that copy's bodies, rows
    ``body_start[c]:body_start[c + 1]`` of ``bodies`` (owners are robot indices within the
    copy). Each row equals what :func:`raycast` returns for the copy alone, bit for bit.

    Args:
        poses: (K * n_robots, 3) robot poses, copy after copy.
        active: (K * n_robots,) which robots need a scan.
        n_robots: robots per copy.
        angles: (n_rays,) ray angles in the robot frame, rad.
        max_range: maximum range, m.
        occ: occupancy grid ``[iy, ix]`` shared by the copies.
        res: cell size, m.
        gx0: grid origin x, m.
        gy0: grid origin y, m.
        bodies: (m, 7) moving bodies of all copies, copy after copy.
        body_start: (K + 1,) first body row of each copy, then m.

    Returns:
        (K * n_robots, n_rays) ranges in metres.
    """
    n = poses.shape[0]
    out = np.full((n, angles.shape[0]), max_range)
    for i in range(n):
        if active[i]:
            c = i // n_robots
            _scan_robot(
                out, i, i - c * n_robots, poses[i], angles, max_range, occ, res, gx0, gy0,
                bodies, body_start[c], body_start[c + 1],
            )  # fmt: skip
    return out


@nb.njit(cache=True, inline="always")
def _point_box_distance(px, py, bx, by, bt, hl, hw):
    c = math.cos(bt)
    s = math.sin(bt)
    lx = abs((px - bx) * c + (py - by) * s) - hl
    ly = abs(-(px - bx) * s + (py - by) * c) - hw
    ox = max(lx, 0.0)
    oy = max(ly, 0.0)
    return math.hypot(ox, oy) + min(max(lx, ly), 0.0)


@nb.njit(cache=True, inline="always")
def _clearance_robot(pose, owner, lx, ly, half_length, half_width, field, field_res, fx0, fy0,
                     bodies, j0, j1):  # fmt: skip
    # the footprint clearance of one robot against the field and bodies[j0:j1]
    fh, fw = field.shape
    x = pose[0]
    y = pose[1]
    c = math.cos(pose[2])
    s = math.sin(pose[2])
    best = _INF
    for p in range(8):
        px = x + lx[p] * c - ly[p] * s
        py = y + lx[p] * s + ly[p] * c
        jx = math.floor((px - fx0) / field_res)
        jy = math.floor((py - fy0) / field_res)
        d = 0.0
        if 0 <= jx < fw and 0 <= jy < fh:
            d = field[jy, jx]
        best = min(best, d)
    reach = 2.0 + half_length + half_width
    for j in range(j0, j1):
        if int(bodies[j, 6]) == owner:
            continue
        bx = bodies[j, 0]
        by = bodies[j, 1]
        if abs(bx - x) > reach + bodies[j, 3] or abs(by - y) > reach + bodies[j, 3]:
            continue
        if bodies[j, 5] == 1.0:
            d = _point_box_distance(bx, by, x, y, pose[2], half_length, half_width)
            best = min(best, d - bodies[j, 3])
            continue
        for p in range(8):
            px = x + lx[p] * c - ly[p] * s
            py = y + lx[p] * s + ly[p] * c
            d = _point_box_distance(px, py, bx, by, bodies[j, 2], bodies[j, 3], bodies[j, 4])
            best = min(best, d)
        cb = math.cos(bodies[j, 2])
        sb = math.sin(bodies[j, 2])
        for p in range(8):
            qx = lx[p] / half_length * bodies[j, 3]
            qy = ly[p] / half_width * bodies[j, 4]
            px = bx + qx * cb - qy * sb
            py = by + qx * sb + qy * cb
            d = _point_box_distance(px, py, x, y, pose[2], half_length, half_width)
            best = min(best, d)
    return best


@nb.njit(cache=True)
def footprint_clearance(
    poses: NDArray[np.float64],
    active: NDArray[np.bool_],
    half_length: float,
    half_width: float,
    field: NDArray[np.float32],
    field_res: float,
    fx0: float,
    fy0: float,
    bodies: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Clearance of each robot's footprint to shelves, walls and the other bodies.

    The static part samples the distance field at 8 boundary points of the footprint (corners
    and edge midpoints), the dynamic part is the exact point-to-box distance of those points to
    each nearby body (and of the body's points to the robot), so the figure is accurate to about
    the field's resolution. Negative values mean overlap.

    Args:
        poses: (n, 3) robot poses.
        active: (n,) robots to evaluate (others get +inf).
        half_length: half the footprint length, m.
        half_width: half the footprint width, m.
        field: static distance field ``[iy, ix]``, m.
        field_res: field sample spacing, m.
        fx0: field origin x, m.
        fy0: field origin y, m.
        bodies: (m, 7) moving bodies; rows owned by robot i are skipped for robot i.

    Returns:
        (n,) clearance in metres.
    """
    n = poses.shape[0]
    out = np.full(n, np.inf)
    lx = np.array([1.0, 1.0, -1.0, -1.0, 1.0, -1.0, 0.0, 0.0]) * half_length
    ly = np.array([1.0, -1.0, 1.0, -1.0, 0.0, 0.0, 1.0, -1.0]) * half_width
    m = bodies.shape[0]
    for i in range(n):
        if active[i]:
            out[i] = _clearance_robot(
                poses[i], i, lx, ly, half_length, half_width, field, field_res, fx0, fy0,
                bodies, 0, m,
            )  # fmt: skip
    return out


@nb.njit(cache=True)
def footprint_clearance_batch(
    poses: NDArray[np.float64],
    active: NDArray[np.bool_],
    n_robots: int,
    half_length: float,
    half_width: float,
    field: NDArray[np.float32],
    field_res: float,
    fx0: float,
    fy0: float,
    bodies: NDArray[np.float64],
    body_start: NDArray[np.int64],
) -> NDArray[np.float64]:
    """:func:`footprint_clearance` over K copies in one call (rows as in :func:`raycast_batch`).

    Returns:
        (K * n_robots,) clearance in metres, each equal to the copy's own figure bit for bit.
    """
    n = poses.shape[0]
    out = np.full(n, np.inf)
    lx = np.array([1.0, 1.0, -1.0, -1.0, 1.0, -1.0, 0.0, 0.0]) * half_length
    ly = np.array([1.0, -1.0, 1.0, -1.0, 0.0, 0.0, 1.0, -1.0]) * half_width
    for i in range(n):
        if active[i]:
            c = i // n_robots
            out[i] = _clearance_robot(
                poses[i], i - c * n_robots, lx, ly, half_length, half_width, field, field_res,
                fx0, fy0, bodies, body_start[c], body_start[c + 1],
            )  # fmt: skip
    return out


def raycast_reference(
    pose: tuple[float, float, float],
    angles: NDArray[np.float64],
    max_range: float,
    occupied: NDArray[np.bool_],
    res: float,
    origin: tuple[float, float],
    bodies: NDArray[np.float64],
    owner: int,
    step: float = 1e-3,
) -> NDArray[np.float64]:
    """Brute-force lidar by marching each ray in ``step`` increments (tests only).

    Args:
        pose: robot pose.
        angles: ray angles in the robot frame.
        max_range: maximum range.
        occupied: grid ``[iy, ix]``.
        res: cell size.
        origin: grid origin.
        bodies: moving bodies (module docstring).
        owner: index of the scanning robot (its own body is ignored).
        step: marching step, m.

    Returns:
        Ranges accurate to ``step``.
    """
    h, w = occupied.shape
    ts = np.arange(0.0, max_range + step, step)
    out = np.full(len(angles), max_range)
    for r, ang in enumerate(angles):
        a = pose[2] + ang
        px = pose[0] + ts * math.cos(a)
        py = pose[1] + ts * math.sin(a)
        ix = np.floor((px - origin[0]) / res).astype(int)
        iy = np.floor((py - origin[1]) / res).astype(int)
        hit = (ix < 0) | (iy < 0) | (ix >= w) | (iy >= h)
        ok = ~hit
        hit[ok] = occupied[iy[ok], ix[ok]]
        for b in bodies:
            if int(b[6]) == owner:
                continue
            if b[5] == 1.0:
                hit |= np.hypot(px - b[0], py - b[1]) <= b[3]
            else:
                c, s = math.cos(b[2]), math.sin(b[2])
                lx = (px - b[0]) * c + (py - b[1]) * s
                ly = -(px - b[0]) * s + (py - b[1]) * c
                hit |= (np.abs(lx) <= b[3]) & (np.abs(ly) <= b[4])
        idx = np.flatnonzero(hit)
        if idx.size:
            out[r] = min(ts[idx[0]], max_range)
    return out
