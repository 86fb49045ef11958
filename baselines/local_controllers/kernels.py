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
#: as baselines.local_controllers.rollouts.CONTACT_GUARD (which imports this module)
CONTACT_GUARD = 0.005
#: the clearance to dynamic points is exact below this (farther points are skipped), m
DYN_EXACT = 0.5


@njit(cache=True, inline="always")
def _field(values, ox, oy, res, x, y):
    # bilinear between sample centres (as critics.field_at); 0 outside the field
    # one division per axis: floor(u) >= w is u >= w for the integer w, and u - 0.5 is the
    # reference's (x - ox) / res - 0.5 (the same rounding)
    h, w = values.shape
    ux = (x - ox) / res
    uy = (y - oy) / res
    if not (x >= ox and y >= oy and ux < w and uy < h):
        return 0.0
    fx = ux - 0.5
    fy = uy - 0.5
    ix, iy = math.floor(fx), math.floor(fy)
    tx, ty = fx - ix, fy - iy
    ix_, iy_ = int(ix), int(iy)
    x0, x1 = min(max(ix_, 0), w - 1), min(max(ix_ + 1, 0), w - 1)
    y0, y1 = min(max(iy_, 0), h - 1), min(max(iy_ + 1, 0), h - 1)
    bottom = (1.0 - tx) * float(values[y0, x0]) + tx * float(values[y0, x1])
    top = (1.0 - tx) * float(values[y1, x0]) + tx * float(values[y1, x1])
    return (1.0 - ty) * bottom + ty * top


@njit(cache=True, inline="always")
def _dynamic_clearance(x, y, c, s, tk, hl, hw, pts, pvel, infl, rate, m):
    # the exact rectangle distance to the predicted points; m: the static clearance of the pose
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
    return _dynamic_clearance(x, y, c, s, tk, hl, hw, pts, pvel, infl, rate, m)


@njit(cache=True, inline="always")
def _probe(values, ox, oy, res, x, y, c, s, probes, p):
    # the field at edge probe p of the pose, as _pose_clearance reads it
    bx, by = probes[p, 0], probes[p, 1]
    return _field(values, ox, oy, res, x + bx * c - by * s, y + bx * s + by * c)


@njit(cache=True, inline="always")
def _above(probes, lo, hi, f_lo, f_hi, m, g):
    # the segment's Lipschitz bound (f_lo + f_hi − g·length)/2 of the reads between probes lo
    # and hi (read: f_lo, f_hi) exceeds m, 1e-9 against rounding (see edge_bound)
    length = math.hypot(probes[hi, 0] - probes[lo, 0], probes[hi, 1] - probes[lo, 1])
    return 0.5 * (f_lo + f_hi - g * length) - 1e-9 > m


@njit(cache=True, inline="always")
def _run_min(values, ox, oy, res, x, y, c, s, probes, lo, hi, f_lo, f_hi, m, g, prune):
    # min(m, reads of probes lo+1 .. hi-1) on a straight edge between the read probes lo, hi,
    # unless the segment bound skips them
    if hi - lo < 2 or (prune and _above(probes, lo, hi, f_lo, f_hi, m, g)):
        return m
    for p in range(lo + 1, hi):
        m = min(m, _probe(values, ox, oy, res, x, y, c, s, probes, p))
    return m


@njit(cache=True, inline="always")
def _edge_min(values, ox, oy, res, x, y, c, s, probes, lo, hi, m, g, prune):
    # min(m, the reads of an edge's probes lo .. hi): both corners, then the interior unless
    # the segment bound skips it, else the middle probe and each half the same way
    f_lo = _probe(values, ox, oy, res, x, y, c, s, probes, lo)
    f_hi = _probe(values, ox, oy, res, x, y, c, s, probes, hi)
    m = min(m, f_lo, f_hi)
    if hi - lo < 2 or (prune and _above(probes, lo, hi, f_lo, f_hi, m, g)):
        return m
    mid = (lo + hi) // 2
    f_mid = _probe(values, ox, oy, res, x, y, c, s, probes, mid)
    m = min(m, f_mid)
    m = _run_min(values, ox, oy, res, x, y, c, s, probes, lo, mid, f_lo, f_mid, m, g, prune)
    return _run_min(values, ox, oy, res, x, y, c, s, probes, mid, hi, f_mid, f_hi, m, g, prune)


@njit(cache=True, inline="always")
def _static_clearance_edges(x, y, c, s, offsets, radius, probes, values, ox, oy, res, slope,
                            reach):  # fmt: skip
    # the static part of _pose_clearance, bit-identical, skipping runs of edge probes that
    # provably read more than the minimum so far (see edge_bound); the circles first
    h, w = values.shape
    m = math.inf
    for o in range(offsets.size):
        q = _field(values, ox, oy, res, x + offsets[o] * c, y + offsets[o] * s) - radius
        m = min(m, q)
    # the Lipschitz bound holds inside the field (0 outside): prune only when every probe is in
    prune = (
        x - ox >= reach and y - oy >= reach and ox + w * res - x >= reach
        and oy + h * res - y >= reach
    )  # fmt: skip
    # |Δf| <= G·(|Δx| + |Δy|) and a body-frame offset d turns into |Δx| + |Δy| <= d·(|c| + |s|)
    g = slope * (abs(c) + abs(s))
    k = probes.shape[0]
    if k >= 2 and k % 2 == 0:
        half = k // 2
        m = _edge_min(values, ox, oy, res, x, y, c, s, probes, 0, half - 1, m, g, prune)
        return _edge_min(values, ox, oy, res, x, y, c, s, probes, half, k - 1, m, g, prune)
    for p in range(k):
        m = min(m, _probe(values, ox, oy, res, x, y, c, s, probes, p))
    return m


@njit(cache=True, inline="always")
def _arc(x0, y0, th0, s0, c0, vi, wi, tk):
    # the exact constant-(v, ω) arc at time tk: x, y, theta, cos theta, sin theta
    th = th0 + wi * tk
    c, s = math.cos(th), math.sin(th)
    if abs(wi) < _W_EPS:
        mid = th0 + 0.5 * wi * tk
        return x0 + vi * tk * math.cos(mid), y0 + vi * tk * math.sin(mid), th, c, s
    return x0 + vi / wi * (s - s0), y0 - vi / wi * (c - c0), th, c, s


@njit(cache=True)
def rollout_clearance(
    x0, y0, th0, v, w, t, offsets, radius, probes, hl, hw, values, ox, oy, res, pts, pvel, infl,
    rate, margin,
):  # fmt: skip
    """Exact constant-(v, ω) arcs and the footprint clearance at every sample up to the first hit.

    Arguments: start pose ``x0, y0, th0``; (n,) candidate velocities ``v, w``; (T,) sample
    times ``t``; the footprint (``offsets`` of the circles on the axis, their ``radius``,
    (k, 2) edge ``probes``, inflated half length ``hl`` and width ``hw``); the static distance
    field (``values`` [iy, ix], origin ``ox, oy``, resolution ``res``); (p, 2) dynamic points
    ``pts`` and their velocities ``pvel``; the dynamic margin ``infl`` at t = 0 and its growth
    ``rate`` per second; the footprint inflation ``margin`` (the hit rule of
    ``RolloutEvaluator._first_hit``).

    Returns:
        x, y, theta, clearance, dynamic clearance (each (n, T)), the clearance and the dynamic
        clearance at the start pose. A rollout ends at its first hit: the clearance is inf
        after it, and the dynamic clearance (to the predicted points alone, whose own first
        contact may come later) goes on. It is exact below ``DYN_EXACT`` and may be any larger
        value (or inf) above it.
    """
    n, nt = v.size, t.size
    xs = np.empty((n, nt))
    ys = np.empty((n, nt))
    ths = np.empty((n, nt))
    cl = np.empty((n, nt))
    cld = np.empty((n, nt))
    s0, c0 = math.sin(th0), math.cos(th0)
    start, start_d = _pose_clearance(
        x0, y0, c0, s0, 0.0, offsets, radius, probes, hl, hw, values, ox, oy, res, pts, pvel, infl,
        rate,
    )  # fmt: skip
    thr = _hit_threshold(start, margin)
    for i in range(n):
        vi, wi = v[i], w[i]
        ended = False
        for k in range(nt):
            tk = t[k]
            x, y, th, c, s = _arc(x0, y0, th0, s0, c0, vi, wi, tk)
            xs[i, k], ys[i, k], ths[i, k] = x, y, th
            if ended:
                cl[i, k] = math.inf
                cld[i, k] = _dynamic_clearance(
                    x, y, c, s, tk, hl, hw, pts, pvel, infl, rate, math.inf
                )[1]
                continue
            cl[i, k], cld[i, k] = _pose_clearance(
                x, y, c, s, tk, offsets, radius, probes, hl, hw, values, ox, oy, res, pts, pvel,
                infl, rate,
            )  # fmt: skip
            ended = cl[i, k] <= thr
    return xs, ys, ths, cl, cld, start, start_d


@njit(cache=True, inline="always")
def _hit_threshold(c0, margin):
    # RolloutEvaluator._first_hit's threshold: a hit is a clearance at or below it
    touch = -margin + CONTACT_GUARD
    if c0 > 0.0:
        return 0.0
    if c0 > touch:
        return max(c0 - 0.01, touch)
    return c0 - 1e-3


@njit(cache=True, inline="always")
def _first_hit(row, t, c0, margin):
    # RolloutEvaluator._first_hit for one candidate: index of the first hit sample, -1 if none
    thr = _hit_threshold(c0, margin)
    for k in range(t.size):
        if row[k] <= thr:
            return k
    return -1


@njit(cache=True)
def candidate_kernel(
    x0, y0, th0, v, w, t, offsets, radius, probes, hl, hw, values, ox, oy, res, pts, pvel, infl,
    rate, slope, reach_in, margin, tx, ty, reach, c_max, speed_cap, reaction, a_brake, alpha,
    angular,
):  # fmt: skip
    """The whole candidate evaluation of a DWA decision in one call.

    :func:`rollout_clearance` (arguments as there, and ``slope, reach_in`` of
    :func:`edge_bound`: the same clearances, fewer field reads), then per candidate what
    :class:`~baselines.local_controllers.rollouts.RolloutEvaluator` derives from it (first
    contact with the floor plan, ``margin`` being the footprint inflation, and with the
    dynamic points; d_free of eq 15), the clearance and velocity critics, the geometry of the
    heading critic without a carrot (target ``tx, ty``; ``reach`` = max(‖target − start‖ −
    heading margin, 0), computed by the caller as the critic does) and the admissible
    set U_a of eq (15) (``reaction``: the control period or 0; ``angular``: also the rotation
    condition). ``speed_cap`` is NaN for none. The same arithmetic, in the same order, as the
    numpy code of the critics, the evaluator and ``DynamicWindowController.admissible``, so
    that every output is bit-identical to theirs.

    Returns:
        x, y, theta, clearance (each (n, T)), start clearance, then (n,) arrays: min clearance,
        t_hit, d_free, t_hit_dynamic, min dynamic clearance, heading target offset dy and dx and
        the heading at the heading sample (the heading score is
        π − |wrap(atan2(dy, dx) − ψ)|, left to numpy's arctan2), clearance score, velocity
        score, eq (15) admissibility.
    """
    n, nt = v.size, t.size
    xs = np.empty((n, nt))
    ys = np.empty((n, nt))
    ths = np.empty((n, nt))
    cl = np.empty((n, nt))
    cld = np.empty((n, nt))
    s0, c0_ = math.sin(th0), math.cos(th0)
    c0, c0d = _pose_clearance(
        x0, y0, c0_, s0, 0.0, offsets, radius, probes, hl, hw, values, ox, oy, res, pts, pvel,
        infl, rate,
    )  # fmt: skip
    thr = _hit_threshold(c0, margin)
    for i in range(n):
        vi, wi = v[i], w[i]
        ended = False  # the rollout ends at its first contact: no clearance after it
        for k in range(nt):
            tk = t[k]
            x, y, th, c, s = _arc(x0, y0, th0, s0, c0_, vi, wi, tk)
            xs[i, k], ys[i, k], ths[i, k] = x, y, th
            if ended:  # the dynamic points only (their first contact may come later)
                cl[i, k] = math.inf
                cld[i, k] = _dynamic_clearance(
                    x, y, c, s, tk, hl, hw, pts, pvel, infl, rate, math.inf
                )[1]
                continue
            m = _static_clearance_edges(
                x, y, c, s, offsets, radius, probes, values, ox, oy, res, slope, reach_in
            )
            cl[i, k], cld[i, k] = _dynamic_clearance(
                x, y, c, s, tk, hl, hw, pts, pvel, infl, rate, m
            )
            ended = cl[i, k] <= thr
    min_cl = np.empty(n)
    t_hit = np.empty(n)
    d_free = np.empty(n)
    t_dyn = np.empty(n)
    min_dyn = np.empty(n)
    h_dy = np.empty(n)
    h_dx = np.empty(n)
    h_psi = np.empty(n)
    s_clear = np.empty(n)
    s_vel = np.empty(n)
    ok = np.empty(n, dtype=np.bool_)
    horizon = t[nt - 1]
    for i in range(n):
        m, md = math.inf, math.inf
        for k in range(nt):
            m = min(m, cl[i, k])
            md = min(md, cld[i, k])
        min_cl[i], min_dyn[i] = m, md
        u = abs(v[i])
        kh = _first_hit(cl[i], t, c0, margin)
        t_free = math.inf
        if kh >= 0:
            t_hit[i] = t[kh]
            t_free = t[kh - 1] if kh > 0 else 0.0
            d_free[i] = u * t_free
        else:
            t_hit[i] = math.inf
            d_free[i] = math.inf
        kd = _first_hit(cld[i], t, c0d, infl)
        t_dyn[i] = t[kd] if kd >= 0 else math.inf
        # heading critic: the sample where the arc last stays short of the target
        cnt = 0
        for k in range(nt):
            if u * t[k] <= reach + 1e-9:
                cnt += 1
        kk = min(max(cnt - 1, 0), nt - 1)
        h_dy[i], h_dx[i], h_psi[i] = ty - ys[i, kk], tx - xs[i, kk], ths[i, kk]
        # clearance critic
        if kh >= 0:
            s_clear[i] = c_max * (t_hit[i] / horizon - 1.0)
        else:
            s_clear[i] = min(max(m, 0.0), c_max)
        # velocity critic
        if math.isnan(speed_cap):
            s_vel[i] = max(v[i], 0.0)
        else:
            s_vel[i] = max(v[i] if v[i] <= speed_cap else 2.0 * speed_cap - v[i], 0.0)
        # eq (15): u·Δt + u²/(2·a_brake) <= d_free, and the same for the rotation
        good = (u * reaction + u * u / (2.0 * a_brake) <= d_free[i] + 1e-9) or kh < 0
        if angular and kh >= 0:
            wa = abs(w[i])
            good = good and (wa * reaction + wa * wa / (2.0 * alpha) <= wa * t_free + 1e-9)
        ok[i] = good and math.isfinite(s_clear[i]) and math.isfinite(s_vel[i])
    return (
        xs, ys, ths, cl, c0, min_cl, t_hit, d_free, t_dyn, min_dyn, h_dy, h_dx, h_psi, s_clear,
        s_vel, ok,
    )  # fmt: skip


@njit(cache=True)
def turn_room_kernel(
    xs, ys, th, need, now, room, s, offsets, radius, probes, values, ox, oy, res
):  # fmt: skip
    """``DynamicWindowController._keeps_turn_room`` for the candidates in ``need``.

    Per candidate, its stop pose (``xs, ys, th``, the rollout sample at the braking stop) keeps
    the turn room when the field there is at least min(``room``, ``now``) − 1 mm (``now``: the
    field at the robot), or when the inflated footprint (circles ``offsets, radius`` and edge
    ``probes``, as :func:`_pose_clearance`) stays clear (>= 0) at every distance of ``s`` along
    a straight drive from it. Candidates outside ``need`` are False (not evaluated): the caller
    keeps only candidates in ``need``. The same arithmetic as the numpy reference.
    """
    n = xs.size
    keeps = np.zeros(n, dtype=np.bool_)
    limit = min(room, now) - 1e-3
    none = np.zeros((0, 2))
    for i in range(n):
        if not need[i]:
            continue
        if _field(values, ox, oy, res, xs[i], ys[i]) >= limit:
            keeps[i] = True
            continue
        c, sn = math.cos(th[i]), math.sin(th[i])
        clear = True
        for j in range(s.size):
            m, _ = _pose_clearance(
                xs[i] + s[j] * c, ys[i] + s[j] * sn, c, sn, 0.0, offsets, radius, probes, 0.0,
                0.0, values, ox, oy, res, none, none, 0.0, 0.0,
            )  # fmt: skip
            if m < 0.0:
                clear = False
                break
        keeps[i] = clear
    return keeps


@njit(cache=True)
def sweep_blocked_kernel(
    x, y, headings, need, offsets, radius, probes, hl, hw, values, ox, oy, res, pts, pvel, infl,
    rate,
):  # fmt: skip
    """Whether ``min`` of the start clearances at (x, y, h), h in ``headings``, is <= ``need``.

    Each clearance is the one that :func:`rollout_clearance` gives for its start pose (the same
    ``math.sin`` and ``math.cos`` of the heading and the same :func:`_pose_clearance` call, the
    other arguments as there), so bit-identical to ``RolloutEvaluator.__call__``'s
    ``start_clearance``. Python's ``min`` keeps its first item when that is NaN (nothing
    compares below it) and passes over later NaNs, so the answer is: the first clearance is a
    number and one of them is <= ``need``. The loop stops at the first such clearance.
    """
    for i in range(headings.size):
        h = headings[i]
        s0, c0 = math.sin(h), math.cos(h)
        clear, _ = _pose_clearance(
            x, y, c0, s0, 0.0, offsets, radius, probes, hl, hw, values, ox, oy, res, pts, pvel,
            infl, rate,
        )  # fmt: skip
        if clear <= need:
            return True
        if i == 0 and clear != clear:  # a NaN first: min() is NaN, never <= need
            return False
    return False


@njit(cache=True, inline="always")
def _linspace(lo, hi, n):
    # numpy's linspace: i·step + lo with step = (hi − lo)/(n − 1), the last value hi itself
    out = np.empty(n)
    step = (hi - lo) / (n - 1)
    for i in range(n):
        out[i] = (i / (n - 1)) * (hi - lo) + lo if step == 0.0 else i * step + lo
    out[n - 1] = hi
    return out


@njit(cache=True)
def grid_kernel(v_lo, v_hi, w_lo, w_hi, n_v, n_w, w_c):
    """The n_v × n_ω candidate grid (u major), as ``DynamicWindowController.sample`` builds it.

    Linearly spaced samples of the window (numpy's linspace arithmetic; v_hi alone for one
    sample, ω_c for one ω sample), the ω sample nearest 0 set to exactly 0 when the window
    straddles it.
    """
    vs = _linspace(v_lo, v_hi, n_v) if n_v > 1 else np.array([v_hi])
    ws = _linspace(w_lo, w_hi, n_w) if n_w > 1 else np.array([w_c])
    if n_w > 1 and w_lo < 0.0 < w_hi:
        k = 0
        for j in range(n_w):
            if abs(ws[j]) < abs(ws[k]):
                k = j
        ws[k] = 0.0
    v = np.empty(n_v * n_w)
    w = np.empty(n_v * n_w)
    for i in range(n_v):
        for j in range(n_w):
            v[i * n_w + j], w[i * n_w + j] = vs[i], ws[j]
    return v, w


@njit(cache=True)
def choose_kernel(scores, ok, weights, min_span):
    """Min-max normalisation over U and the argmax of G = Σ weight·normalised term (eq 18).

    ``scores`` (K, n) raw terms in the order of ``weights`` (K,) and ``min_span`` (K,); ``ok``
    (n,) the admissible set U (not empty). The arithmetic and the summation order of
    :func:`~baselines.local_controllers.objective.normalise` and the controller's weighted sum.

    Returns:
        The index of the best candidate (the first of equals) and the (K, n) normalised terms.
    """
    n_k, n = scores.shape
    norm = np.zeros((n_k, n))
    g = np.zeros(n)
    for k in range(n_k):
        lo, hi = math.inf, -math.inf
        for i in range(n):
            if ok[i]:
                lo = min(lo, scores[k, i])
                hi = max(hi, scores[k, i])
        span = max(hi - lo, min_span[k])
        if span > 1e-12:
            for i in range(n):
                if ok[i]:
                    norm[k, i] = (scores[k, i] - lo) / span
        for i in range(n):
            g[i] = g[i] + weights[k] * norm[k, i] if k > 0 else weights[k] * norm[k, i]
    best, top = -1, -math.inf
    for i in range(n):
        if ok[i] and (best < 0 or g[i] > top):
            best, top = i, g[i]
    return best, norm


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


@njit(cache=True)
def gap_deposit_kernel(x0, y0, xs, ys, a, b, admissible, heading):
    """The crossings of Step 5 in one call: admissible ants per gap, the best ant's gaps.

    The same crossings as :func:`crossings_kernel` (masked by ``admissible``); the best ant is
    the first maximum of ``heading`` over the admissible ones (as ``np.argmax``).

    Returns:
        (G,) crossing counts, (G,) whether the best ant crosses each gap (all False when no ant
        is admissible).
    """
    cross = crossings_kernel(x0, y0, xs, ys, a, b)
    n, g_n = cross.shape
    counts = np.zeros(g_n, dtype=np.int64)
    best, top = -1, -math.inf
    for i in range(n):
        if admissible[i]:
            for g in range(g_n):
                if cross[i, g]:
                    counts[g] += 1
            if best < 0 or heading[i] > top:
                best, top = i, heading[i]
    crossed = np.zeros(g_n, dtype=np.bool_)
    if best >= 0:
        for g in range(g_n):
            crossed[g] = cross[best, g]
    return counts, crossed


def field_slope(values: NDArray[np.float32], resolution: float) -> float:
    """A bound G on the slope of the bilinear field read :func:`_field` inside the field.

    Between sample centres the read is bilinear, so |∂f/∂x| ≤ max |Δx sample| / resolution
    (and the same in y), and |f(p) − f(q)| ≤ G·(|Δx| + |Δy|) with G the larger of the two;
    beyond the outer centres the read is constant along the clamped axis. (Outside the field
    it reads 0: the bound holds only between points inside.) A distance field gives G ≈ 1.
    """
    v = np.asarray(values, dtype=np.float64)
    dx = float(np.abs(np.diff(v, axis=1)).max()) if v.shape[1] > 1 else 0.0
    dy = float(np.abs(np.diff(v, axis=0)).max()) if v.shape[0] > 1 else 0.0
    return max(dx, dy) / resolution * (1.0 + 1e-12)


def edge_bound(
    probes: NDArray[np.float64], values: NDArray[np.float32], resolution: float
) -> tuple[float, float]:
    """What lets the candidate kernel skip edge probes: the field's slope and the border reach.

    The probes of each edge (``Footprint.corners``: two runs of equal length, front then rear
    edge, evenly spaced on a straight segment) are read as: both corners; then, unless skipped,
    the middle probe; then the interior of each half unless skipped. The reads along a segment
    from a to b are at least (f(a) + f(b) − G·‖b − a‖·(|cos θ| + |sin θ|))/2 (a body-frame
    offset d turns into |Δx| + |Δy| ≤ d·(|cos θ| + |sin θ|) in the world, and the field changes
    by at most G·(|Δx| + |Δy|), G of :func:`field_slope`), so a run whose bound (1e-9 less
    against rounding) exceeds the pose's minimum so far (circles, then the probes read) cannot
    lower it and is skipped. The clearance is then exactly the one of reading every probe. The
    bound holds only between points inside the field (it reads 0 outside): a pose closer to
    the field's border than the returned reach reads every probe.

    Args:
        probes: (k, 2) probe offsets in the body frame.
        values: the distance field.
        resolution: field spacing, m.

    Returns:
        G, and the distance from the pose to the field's border beyond which every probe lies
        inside the field.
    """
    reach = float(np.hypot(probes[:, 0], probes[:, 1]).max()) + resolution if len(probes) else 0.0
    return field_slope(values, resolution), reach


def warm_up() -> None:
    """Compiles (or loads from the cache) the kernels with the argument types used."""
    f = np.zeros(1)
    z2 = np.zeros((1, 2))
    vals = np.ones((4, 4), dtype=np.float32)
    rollout_clearance(0.0, 0.0, 0.0, f, f, f + 0.1, f, 0.3, z2, 0.4, 0.3, vals, 0.0, 0.0, 0.05,
                      z2, z2, 0.0, 0.0, 0.05)  # fmt: skip
    crossings_kernel(0.0, 0.0, np.zeros((1, 1)), np.zeros((1, 1)), z2, z2 + 1.0)
    candidate_kernel(0.0, 0.0, 0.0, f, f, f + 0.1, f, 0.3, z2, 0.4, 0.3, vals, 0.0, 0.0, 0.05,
                     z2, z2, 0.0, 0.0, 1.0, 0.5, 0.05, 1.0, 0.0, 1.0, 1.5, math.nan, 0.1, 1.0,
                     1.0, True)  # fmt: skip
    choose_kernel(np.zeros((1, 1)), np.ones(1, dtype=np.bool_), np.ones(1), np.zeros(1))
    grid_kernel(0.0, 1.0, -1.0, 1.0, 2, 3, 0.0)
    turn_room_kernel(f, f, f, np.ones(1, dtype=np.bool_), 1.0, 0.5, f + 0.1, f, 0.3, z2, vals,
                     0.0, 0.0, 0.05)  # fmt: skip
    sweep_blocked_kernel(0.0, 0.0, f, 0.0, f, 0.3, z2, 0.4, 0.3, vals, 0.0, 0.0, 0.05, z2, z2, 0.0,
                         0.0)  # fmt: skip
    gap_deposit_kernel(0.0, 0.0, np.zeros((1, 1)), np.zeros((1, 1)), z2, z2 + 1.0,
                       np.ones(1, dtype=np.bool_), np.zeros(1))  # fmt: skip


def as_float_field(values: NDArray[np.floating]) -> NDArray[np.float32]:
    """The distance field values as a C-contiguous float32 array (one dtype, one compilation)."""
    return np.ascontiguousarray(values, dtype=np.float32)
