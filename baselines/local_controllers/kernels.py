"""Numba kernels of the DWA decision: rollout + footprint clearance, and gap crossings.

These compute exactly what the readable numpy reference computes
(:func:`baselines.local_controllers.dwa.rollout` with
:func:`baselines.local_controllers.critics.footprint_clearance`, and
:func:`baselines.local_controllers.aco_weights.crossings`), one candidate at a time in compiled
loops; ``tests/test_dwa.py`` checks that both give the same candidate scores. They exist because
the numpy version allocates (n, T, probes, points) temporaries and spends most of a decision in
NumPy call overhead (about 6 ms of CPU per decision against the 1 ms target).

Moving obstacles: each dynamic point carries a velocity (from the obstacle tracker, zero when
unknown); at rollout time t the point is at p + vel·t and its margin is
``inflation + inflation_rate·t`` (prediction uncertainty grows with time).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

_W_EPS = 1e-6  # as acodwa_env.kinematics.unicycle_step
#: the clearance to dynamic points is exact below this (farther points are skipped), m
DYN_EXACT = 0.5


@njit(cache=True, inline="always")
def _field(values, ox, oy, res, x, y):
    # bilinear between sample centres (as critics.field_at); 0 outside the field
    h, w = values.shape
    if x < ox or y < oy or math.floor((x - ox) / res) >= w or math.floor((y - oy) / res) >= h:
        return 0.0
    fx = (x - ox) / res - 0.5
    fy = (y - oy) / res - 0.5
    ix, iy = math.floor(fx), math.floor(fy)
    tx, ty = fx - ix, fy - iy
    x0, x1 = min(max(ix, 0), w - 1), min(max(ix + 1, 0), w - 1)
    y0, y1 = min(max(iy, 0), h - 1), min(max(iy + 1, 0), h - 1)
    bottom = (1.0 - tx) * float(values[y0, x0]) + tx * float(values[y0, x1])
    top = (1.0 - tx) * float(values[y1, x0]) + tx * float(values[y1, x1])
    return (1.0 - ty) * bottom + ty * top


@njit(cache=True)
def _pose_clearance(
    x, y, c, s, tk, offsets, radius, probes, hl, hw, values, ox, oy, res, pts, pvel, infl, rate
):
    # c, s: cosine and sine of the heading (the caller has them from the arc)
    m = math.inf
    for o in range(offsets.size):
        q = _field(values, ox, oy, res, x + offsets[o] * c, y + offsets[o] * s) - radius
        m = min(m, q)
    for p in range(probes.shape[0]):
        bx, by = probes[p, 0], probes[p, 1]
        m = min(m, _field(values, ox, oy, res, x + bx * c - by * s, y + bx * s + by * c))
    margin = infl + rate * tk
    reach = math.sqrt(hl * hl + hw * hw) + margin
    md = math.inf
    for p in range(pts.shape[0]):
        dx = pts[p, 0] + pvel[p, 0] * tk - x
        dy = pts[p, 1] + pvel[p, 1] * tk - y
        # no point farther than reach + max(min clearance so far, DYN_EXACT) matters: the
        # combined clearance stays exact, the dynamic one is exact below DYN_EXACT
        far = max(min(m, md), DYN_EXACT) + reach
        if dx * dx + dy * dy > far * far:
            continue
        ax = abs(dx * c + dy * s) - hl
        ay = abs(dy * c - dx * s) - hw
        ox_, oy_ = max(ax, 0.0), max(ay, 0.0)
        d = math.sqrt(ox_ * ox_ + oy_ * oy_) + min(max(ax, ay), 0.0)
        md = min(md, d - margin)
    return min(m, md), md


@njit(cache=True)
def rollout_clearance(
    x0, y0, th0, v, w, t, offsets, radius, probes, hl, hw, values, ox, oy, res, pts, pvel, infl,
    rate,
):  # fmt: skip
    """Exact constant-(v, ω) arcs and the footprint clearance at every sample.

    Arguments: start pose ``x0, y0, th0``; (n,) candidate velocities ``v, w``; (T,) sample
    times ``t``; the footprint (``offsets`` of the circles on the axis, their ``radius``,
    (k, 2) edge ``probes``, inflated half length ``hl`` and width ``hw``); the static distance
    field (``values`` [iy, ix], origin ``ox, oy``, resolution ``res``); (p, 2) dynamic points
    ``pts`` and their velocities ``pvel``; the dynamic margin ``infl`` at t = 0 and its growth
    ``rate`` per second.

    Returns:
        x, y, theta, clearance, dynamic clearance (each (n, T)), the clearance and the dynamic
        clearance at the start pose. The dynamic clearance (to the predicted points alone) is
        exact below ``DYN_EXACT`` and may be any larger value (or inf) above it.
    """
    n, nt = v.size, t.size
    xs = np.empty((n, nt))
    ys = np.empty((n, nt))
    ths = np.empty((n, nt))
    cl = np.empty((n, nt))
    cld = np.empty((n, nt))
    s0, c0 = math.sin(th0), math.cos(th0)
    for i in range(n):
        vi, wi = v[i], w[i]
        for k in range(nt):
            tk = t[k]
            th = th0 + wi * tk
            c, s = math.cos(th), math.sin(th)
            if abs(wi) < _W_EPS:
                mid = th0 + 0.5 * wi * tk
                x = x0 + vi * tk * math.cos(mid)
                y = y0 + vi * tk * math.sin(mid)
            else:
                x = x0 + vi / wi * (s - s0)
                y = y0 - vi / wi * (c - c0)
            xs[i, k], ys[i, k], ths[i, k] = x, y, th
            cl[i, k], cld[i, k] = _pose_clearance(
                x, y, c, s, tk, offsets, radius, probes, hl, hw, values, ox, oy, res, pts, pvel,
                infl, rate,
            )  # fmt: skip
    start, start_d = _pose_clearance(
        x0, y0, c0, s0, 0.0, offsets, radius, probes, hl, hw, values, ox, oy, res, pts, pvel, infl,
        rate,
    )  # fmt: skip
    return xs, ys, ths, cl, cld, start, start_d


@njit(cache=True)
def crossings_kernel(x0, y0, xs, ys, a, b):
    """(n, G) booleans: does the polyline start → (xs[i], ys[i]) cross segment a[g]–b[g]."""
    n, nt = xs.shape
    g_n = a.shape[0]
    out = np.zeros((n, g_n), dtype=np.bool_)
    for i in range(n):
        for g in range(g_n):
            ax, ay, bx, by = a[g, 0], a[g, 1], b[g, 0], b[g, 1]
            abx, aby = bx - ax, by - ay
            px, py = x0, y0
            for k in range(nt):
                qx, qy = xs[i, k], ys[i, k]
                d1 = abx * (py - ay) - aby * (px - ax)
                d2 = abx * (qy - ay) - aby * (qx - ax)
                qpx, qpy = qx - px, qy - py
                d3 = qpx * (ay - py) - qpy * (ax - px)
                d4 = qpx * (by - py) - qpy * (bx - px)
                if d1 * d2 <= 0 and d3 * d4 <= 0 and (d1 != 0 or d2 != 0):
                    out[i, g] = True
                    break
                px, py = qx, qy
    return out


def warm_up() -> None:
    """Compiles (or loads from the cache) both kernels with the argument types used."""
    f = np.zeros(1)
    z2 = np.zeros((1, 2))
    vals = np.ones((4, 4), dtype=np.float32)
    rollout_clearance(0.0, 0.0, 0.0, f, f, f + 0.1, f, 0.3, z2, 0.4, 0.3, vals, 0.0, 0.0, 0.05,
                      z2, z2, 0.0, 0.0)  # fmt: skip
    crossings_kernel(0.0, 0.0, np.zeros((1, 1)), np.zeros((1, 1)), z2, z2 + 1.0)


def as_float_field(values: NDArray[np.floating]) -> NDArray[np.float32]:
    """The distance field values as a C-contiguous float32 array (one dtype, one compilation)."""
    return np.ascontiguousarray(values, dtype=np.float32)
