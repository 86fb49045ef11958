"""Compiled (numba) kernels of the camera simulation and of the perception pipeline.

Each kernel is the fast twin of a numpy stage that stays callable as its reference
(``method="reference"``; the tests compare them): the level-view cast and shading of the static
map and its warp into the camera (the expected view, bit-exact), the eq-(6) robust fit with its
exact median, the eq-(6) calibration fused with the eq-(7) difference, the shade test and its
growth, the level-view profile and the eq-(2) contact points of a blob, the gradient-orientation
histograms of the eq-(8) feature, and the parts of a merged blob's cut. Pure functions of their
arguments (scratch arrays are allocated inside); no ``fastmath``, so float results follow the
written operation order.

Importing this module imports numba but not OpenCV; kernels are compiled on first use and
cached on disk (``cache=True``), as in :mod:`acodwa_env.sim.lidar`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

# Material indices, as in :mod:`acodwa_env.perception.scene` (SHELF, WALL).
_SHELF = 0
_WALL = 1


# ---------------------------------------------------------------------- exact float modulo
@nb.njit(cache=True, inline="always")
def _mod1(x):
    """``np.mod(x, 1.0)``, exactly (``x - floor(x)`` rounds like numpy's fmod-based mod)."""
    return x - math.floor(x)


@nb.njit(cache=True, inline="always")
def _mod_below(x, b, thr):
    """``np.mod(x, b) < thr`` for ``0 < thr < b``, exactly.

    The quotient estimate ``x - floor(x / b) * b`` is off by a few ulps at most; only values
    within ``1e-9`` of a decision boundary (0, ``thr`` or ``b``) take the exact ``np.mod``.
    """
    r = x - math.floor(x / b) * b
    tol = 1e-9 * (1.0 + abs(x))
    if tol < r < thr - tol:
        return True
    if thr + tol < r < b - tol:
        return False
    return np.mod(x, b) < thr


# ---------------------------------------------------------------------- exact median
@nb.njit(cache=True)
def _select(x, lo, hi, k):
    """Quickselect: reorders ``x[lo:hi + 1]`` so that ``x[k]`` is its k-th smallest; returns it."""
    while hi > lo:
        mid = (lo + hi) >> 1
        a, b, c = x[lo], x[mid], x[hi]
        if a > b:
            a, b = b, a
        if b > c:
            b = c
        piv = max(a, b)  # median of three
        i, j = lo, hi
        while i <= j:
            while x[i] < piv:
                i += 1
            while x[j] > piv:
                j -= 1
            if i <= j:
                x[i], x[j] = x[j], x[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return x[k]
    return x[k]


@nb.njit(cache=True)
def median(x, n, scratch):
    """``np.median(x[:n])`` exactly (the mean of the two middle values for even ``n``).

    Floyd-Rivest style: a sorted sample of 127 values gives two bounds that bracket the middle
    ranks with near certainty; one pass counts the values below the lower bound and copies
    those between the bounds, and quickselect runs on that short window. When the bounds miss
    (a rare draw), quickselect runs on a copy of all values. Always exact.

    Args:
        x: values (not modified).
        n: how many of them (>= 1).
        scratch: float64 work array of at least ``n`` entries.
    """
    k1 = (n - 1) // 2
    k2 = n // 2
    if n > 2048:
        ns = 127
        step = n // ns
        sample = np.empty(ns)
        for i in range(ns):
            sample[i] = x[i * step + step // 2]
        sample.sort()
        mid = (k1 * ns) // n
        lo_v = sample[max(mid - 20, 0)]
        hi_v = sample[min(mid + 20, ns - 1)]
        below = 0
        m = 0
        for q in range(n):  # branch-free: the comparisons are unpredictable
            v = x[q]
            below += v < lo_v
            scratch[m] = v
            m += (v >= lo_v) & (v <= hi_v)
        if below <= k1 and k2 < below + m:
            return _middle(scratch, m, k1 - below, k2 - below)
    scratch[:n] = x[:n]
    return _middle(scratch, n, k1, k2)


@nb.njit(cache=True)
def _middle(x, m, k1, k2):
    """Mean of the ``k1``-th and ``k2``-th smallest of ``x[:m]`` (``k2`` is ``k1`` or the next).

    After quickselect every value right of ``k1`` is at least ``x[k1]``, so the next rank is
    their minimum (a second quickselect on the partitioned array is slow).
    """
    v1 = _select(x, 0, m - 1, k1)
    if k2 == k1:
        return v1
    v2 = x[k1 + 1]
    for q in range(k1 + 2, m):
        v2 = min(v2, x[q])
    return 0.5 * (v1 + v2)


# ---------------------------------------------------------------------- static level view
@nb.njit(cache=True, inline="always")
def _slab(ox, oy, dx, dy, cb, sb, bx, by, hx, hy):
    """Entry and exit of the ray ``o + t d`` through an oriented box.

    ``Renderer._cast``'s slab test, the same operations in the same order (so the same
    floats).

    Returns:
        ``(hit, t_in, t_out, nx, ny, fu)``: the entry normal and face coordinate are
        computed for misses too (as the reference does).
    """
    rx = ox - bx
    ry = oy - by
    lx_ = cb * rx + sb * ry
    ly_ = -sb * rx + cb * ry
    ldx = cb * dx + sb * dy
    ldy = -sb * dx + cb * dy
    ix = 1.0 / (1e-12 if abs(ldx) < 1e-12 else ldx)
    iy = 1.0 / (1e-12 if abs(ldy) < 1e-12 else ldy)
    tx1 = (-hx - lx_) * ix
    tx2 = (hx - lx_) * ix
    ty1 = (-hy - ly_) * iy
    ty2 = (hy - ly_) * iy
    txn = min(tx1, tx2)
    tyn = min(ty1, ty2)
    tin = max(txn, tyn)
    tout = min(max(tx1, tx2), max(ty1, ty2))
    if txn >= tyn:  # the ray enters through an x face
        lnx = -np.sign(ldx)
        lny = 0.0
        fu = ly_ + tin * ldy + hy
    else:
        lnx = 0.0
        lny = -np.sign(ldy)
        fu = lx_ + tin * ldx + hx
    hit = tout > tin and tin > 1e-3
    return hit, tin, tout, cb * lnx - sb * lny, sb * lnx + cb * lny, fu


@nb.njit(cache=True)
def static_level_view(
    ox, oy, c, s, col_a, row_s, H, f, cyv, far,
    pcx, pcy, pcos, psin, phx, phy, pz0, pz1, pmat,
    floor_tex, lx, ly, lz, full,
):  # fmt: skip
    """Casts and shades the static boxes (shelves, walls) and the floor in the level view.

    The same arithmetic as ``Renderer._cast`` (slab test per box and column, z-buffer keyed by
    the entry distance; painted front to back, ties resolved as the reference's painting in
    index order) followed by
    the shading of ``Renderer._static_view_reference`` (floor texture and seams, ceiling,
    Lambert-shaded shelf and wall albedo), fused into one pass per column: every level column
    is one vertical plane, so each box covers one run of rows of it. The cost is
    ``O(boxes x columns + pixels)``; nothing per box and column is stored unless ``full``.

    Args:
        ox: camera x in the world, m.
        oy: camera y in the world, m.
        c: cosine of the robot heading.
        s: sine of the robot heading.
        col_a: (wv,) lateral slope of each level column.
        row_s: (hv,) elevation slope of each level row.
        H: camera height, m.
        f: level-view focal length, px.
        cyv: level-view principal row, px.
        far: boxes whose nearest entry is at least this far are not drawn, m.
        pcx: (n,) box centre x, m.
        pcy: (n,) box centre y, m.
        pcos: (n,) cosine of the box orientation.
        psin: (n,) sine of the box orientation.
        phx: (n,) half length, m.
        phy: (n,) half width, m.
        pz0: (n,) bottom height, m.
        pz1: (n,) top height, m.
        pmat: (n,) material of each box (shelf or wall).
        floor_tex: (256, 256) float32 floor texture (offsets from 0.5).
        lx: x component of the ceiling light direction.
        ly: y component of the ceiling light direction.
        lz: z component of the ceiling light direction.
        full: also return the z-buffer and the per-box ray data (else 1 x 1 placeholders).

    Returns:
        ``(img, floor, depth, label, top, t_in, nx, ny, fu)``: *transposed* (column, row)
        per-pixel arrays, the float32 linear radiance, the uint8 floor flag, the entry distance
        (inf: nothing), box index (-1: floor or ceiling) and top-face flag; then per box and
        column the entry distance, face normal and face coordinate.
    """
    n = pcx.size
    w = col_a.size
    hv = row_s.size
    inf = np.inf
    # which boxes are drawn: the reference skips a box whose nearest entry over all columns
    # is >= far; decide from bounds and run the exact test only when they do not
    dmax = 1.0
    for j in range(w):
        dmax = max(dmax, math.sqrt(1.0 + col_a[j] * col_a[j]))
    drawn = np.ones(n, dtype=np.bool_)
    for p in range(n):
        dist = math.hypot(pcx[p] - ox, pcy[p] - oy)
        rad = math.hypot(phx[p], phy[p])
        if dist + rad < far:
            continue  # every entry (a forward distance) is nearer than the farthest corner
        tmin = inf
        if (dist - rad) / dmax < far:
            for j in range(w):
                hit, tin, _, _, _, _ = _slab(
                    ox, oy, c + col_a[j] * s, s - col_a[j] * c, pcos[p], psin[p],
                    pcx[p], pcy[p], phx[p], phy[p],
                )  # fmt: skip
                if hit:
                    tmin = min(tmin, tin)
        drawn[p] = tmin < far
    nw = w if full else 1
    t_in = np.full((n, nw), inf)
    nx = np.zeros((n, nw))
    ny = np.zeros((n, nw))
    fu = np.zeros((n, nw))
    # column-major outputs (one level column is contiguous): transposed views are returned
    img = np.empty((w, hv), dtype=np.float32)
    floor = np.zeros((w, hv), dtype=np.uint8)
    shape = (w, hv) if full else (1, hv)
    depth = np.empty(shape)
    label = np.empty(shape, dtype=np.int64)
    top = np.empty(shape, dtype=np.bool_)
    ti_j = np.empty(n)
    to_j = np.empty(n)
    order = np.empty(n, dtype=np.int64)
    nx_j = np.empty(n)
    ny_j = np.empty(n)
    fu_j = np.empty(n)
    a1 = f * (pz1 - H)
    a0 = f * (pz0 - H)
    fwd = np.empty(hv)
    for r in range(hv):
        fwd[r] = H / max(-row_s[r], 1e-9)
    ceiling = np.float32(0.28)
    seam_dark = np.float32(0.17)
    for j in range(w):
        gx = c + col_a[j] * s
        gy = s - col_a[j] * c
        for p in range(n):
            hit, tin, tout, nxp, nyp, fup = _slab(
                ox, oy, gx, gy, pcos[p], psin[p], pcx[p], pcy[p], phx[p], phy[p]
            )
            ti_j[p] = tin if hit else inf
            to_j[p] = tout
            nx_j[p] = nxp
            ny_j[p] = nyp
            fu_j[p] = fup
            if full:
                if hit:
                    t_in[p, j] = tin
                nx[p, j] = nxp
                ny[p, j] = nyp
                fu[p, j] = fup
        jj = j if full else 0
        dcol = depth[jj]
        lcol = label[jj]
        tcol = top[jj]
        dcol[:] = inf
        lcol[:] = -1
        tcol[:] = False
        # z-buffer of this column, painted front to back: the hit boxes sorted by entry
        # distance (ties by index, as the reference's strict z-test painting in index order),
        # each paints only its rows not yet painted; while the painted rows form one run
        # (boxes standing on the floor and taller than the camera always do) the rows
        # are skipped without testing them
        nh = 0
        for p in range(n):
            if ti_j[p] != inf and drawn[p]:
                t = ti_j[p]
                b = nh - 1
                while b >= 0 and ti_j[order[b]] > t:  # insertion sort, stable
                    order[b + 1] = order[b]
                    b -= 1
                order[b + 1] = p
                nh += 1
        pt = hv  # painted run [pt, pb] (empty)
        pb = -1
        run = True
        for a in range(nh):
            p = order[a]
            ti = ti_j[p]
            to = to_j[p]
            side_top = cyv - a1[p] / ti
            lo = cyv - a1[p] / to if pz1[p] < H else side_top
            hi = cyv - a0[p] / to if pz0[p] > H else cyv - a0[p] / ti
            r_lo = max(math.ceil(lo), 0)
            r_hi = min(math.floor(hi), hv - 1)
            if r_lo > r_hi:
                continue
            if run and pb < 0:
                spans = ((r_lo, r_hi + 1), (0, 0))
                pt, pb = r_lo, r_hi
            elif run and r_lo <= pb + 1 and r_hi >= pt - 1:
                spans = ((r_lo, min(pt, r_hi + 1)), (max(pb + 1, r_lo), r_hi + 1))
                pt, pb = min(pt, r_lo), max(pb, r_hi)
            else:
                run = False
                for r in range(r_lo, r_hi + 1):
                    if lcol[r] < 0:
                        dcol[r] = ti
                        lcol[r] = p
                        tcol[r] = r < side_top
                continue
            for sp in spans:
                for r in range(sp[0], sp[1]):
                    dcol[r] = ti
                    lcol[r] = p
                    tcol[r] = r < side_top
        out = img[j]
        last = -1
        for r in range(hv):
            p = lcol[r]
            rs = row_s[r]
            if p >= 0:
                if p != last:  # the terms that depend on the box and column only
                    last = p
                    u = fu_j[p]
                    side = max(nx_j[p] * lx + ny_j[p] * ly, 0.0)
                    shelf = pmat[p] == _SHELF
                    if shelf:
                        beam_u = _mod_below(u, 2.5, 0.08)  # np.mod(u, 2.5) < 0.08
                        k_u = np.int64(math.floor(u / 0.45)) * 7
                    else:
                        wall = 0.66 + 0.05 * (1.0 if _mod_below(u, 3.0, 0.1) else 0.0)
                lam = lz if tcol[r] else side
                if shelf:
                    # np.mod(z, 0.5) = np.mod(2 z, 1) / 2 and z / 0.5 = 2 z, exactly
                    z2 = 2.0 * (H + ti_j[p] * rs)
                    fz = math.floor(z2)
                    if beam_u or 0.5 * (z2 - fz) < 0.07:
                        alb = 0.72
                    else:
                        alb = 0.3 + 0.25 * float((k_u + np.int64(fz) * 3) % 4) / 3
                else:
                    alb = wall
                out[r] = np.float32(alb * (0.6 + 0.4 * lam))
            elif rs < -1e-6:
                floor[j, r] = 1
                fx = ox + fwd[r] * gx
                fy = oy + fwd[r] * gy
                tx = np.int64(math.floor(fx / 0.04)) & 255
                ty = np.int64(math.floor(fy / 0.04)) & 255
                val = np.float32(0.5 + floor_tex[ty, tx])
                if _mod1(fx) < 0.03 or _mod1(fy) < 0.03:
                    val = val - seam_dark
                out[r] = val
            else:
                out[r] = ceiling
    return img, floor, depth, label, top, t_in, nx, ny, fu


# ---------------------------------------------------------------------- eq (6): light calibration
@nb.njit(cache=True)
def _solve_spd(m, y):
    """Solves ``m x = y`` for a small symmetric positive definite ``m`` (Cholesky)."""
    k = y.size
    low = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1):
            acc = m[i, j]
            for q in range(j):
                acc -= low[i, q] * low[j, q]
            if i == j:
                if acc <= 0.0:
                    return np.full(k, np.nan)
                low[i, i] = math.sqrt(acc)
            else:
                low[i, j] = acc / low[j, j]
    z = np.empty(k)
    for i in range(k):
        acc = y[i]
        for q in range(i):
            acc -= low[i, q] * z[q]
        z[i] = acc / low[i, i]
    x = np.empty(k)
    for i in range(k - 1, -1, -1):
        acc = z[i]
        for q in range(i + 1, k):
            acc -= low[q, i] * x[q]
        x[i] = acc / low[i, i]
    return x


@nb.njit(cache=True)
def fit_photometric(frame, background, stride, spatial, n_iter, gamma_lo, gamma_hi):
    """Eq (6) fit, ``log B = log k_c + gamma log f (+ quadratic terms in u, v)``.

    The estimator of :func:`acodwa_env.perception.pipeline.fit_photometric_reference` in one
    compiled pass: the usable samples (every ``stride``-th pixel, neither dark nor saturated in
    either image) are gathered once as the columns of the design matrix
    ``X = (1, log f, u, v, u^2, v^2, u v; log B)`` (logs from a 256-entry table), then each
    trimming iteration takes the residuals' exact median (:func:`median`) and solves the
    normal equations of the kept samples: all samples' ``X X^T`` minus the trimmed ones'
    (BLAS), Cholesky 7 x 7. Without ``spatial`` the quadratic rows are zero, which decouples
    them (the 1e-6 ridge sets their coefficients to 0).

    Args:
        frame: denoised uint8 frame.
        background: denoised uint8 expected view.
        stride: pixel subsampling.
        spatial: fit the quadratic terms of ``log k_c``.
        n_iter: trimming iterations.
        gamma_lo: lowest plausible ``gamma``.
        gamma_hi: highest plausible ``gamma``.

    Returns:
        ``(ok, coef, sigma)``: whether enough samples were usable (else ``sigma`` is the std
        of ``f - B`` over the samples and ``coef`` is meaningless), the coefficients
        ``(log k_c, gamma, q_u, q_v, q_uu, q_vv, q_uv)`` and the robust residual std, grey
        levels.
    """
    h, w = frame.shape
    nr = (h + stride - 1) // stride
    nc = (w + stride - 1) // stride
    m = nr * nc
    log_lut = np.zeros(256)
    for i in range(1, 256):
        log_lut[i] = np.float32(math.log(np.float32(i) / np.float32(255.0)))
    sel_r = np.empty(m, dtype=np.int64)
    sel_c = np.empty(m, dtype=np.int64)
    hw = 0.5 * w
    n = 0
    s1 = 0.0
    s2 = 0.0
    for i in range(nr):
        r = i * stride
        for jj in range(nc):
            col = jj * stride
            fi = frame[r, col]
            bi = background[r, col]
            d = float(fi) - float(bi)
            s1 += d
            s2 += d * d
            if fi > 6 and fi < 249 and bi > 6 and bi < 249:
                sel_r[n] = r
                sel_c[n] = col
                n += 1
    coef = np.zeros(7)
    if n < 50:
        mean = s1 / m
        return False, coef, math.sqrt(max(s2 / m - mean * mean, 0.0))
    x = np.empty((8, n))
    for q in range(n):
        r = sel_r[q]
        col = sel_c[q]
        x[0, q] = 1.0
        x[1, q] = log_lut[frame[r, col]]
        x[7, q] = log_lut[background[r, col]]
        u = np.float32((col - 0.5 * (w - 1)) / hw) if spatial else np.float32(0.0)
        v = np.float32((r - 0.5 * (h - 1)) / hw) if spatial else np.float32(0.0)
        x[2, q] = u
        x[3, q] = v
        x[4, q] = u * u  # float32 products, as the reference's design matrix
        x[5, q] = v * v
        x[6, q] = u * v
    xd = x[:7]
    res = np.empty(n)
    scratch = np.empty(n)
    for q in range(n):
        res[q] = x[7, q] - x[1, q]
    coef[0] = median(res, n, scratch)
    coef[1] = 1.0
    keep = np.ones(n, dtype=np.bool_)
    g_all = np.dot(x, x.T)
    ata = np.empty((7, 7))
    aty = np.empty(7)
    for it in range(n_iter):
        pred = np.dot(coef, xd)
        for q in range(n):
            res[q] = abs(x[7, q] - pred[q])
        thr = max(2.5 * 1.4826 * median(res, n, scratch), 0.06)
        nk = 0
        changed = 0
        for q in range(n):
            k = res[q] < thr
            changed += k != keep[q]
            keep[q] = k
            nk += k
        if nk < 30:
            break
        if it > 0 and changed == 0:
            break  # converged: the same samples give the same solution (exactly)
        # the kept samples' normal equations: all samples' minus the trimmed ones'
        xt = np.empty((8, n - nk))
        t = 0
        for q in range(n):
            if not keep[q]:
                for c in range(8):
                    xt[c, t] = x[c, q]
                t += 1
        g_out = np.dot(xt, xt.T)
        for c in range(7):
            aty[c] = g_all[c, 7] - g_out[c, 7]
            for d in range(7):
                ata[c, d] = g_all[c, d] - g_out[c, d]
            ata[c, c] += 1e-6
        new = _solve_spd(ata, aty)
        if not (gamma_lo <= new[1] <= gamma_hi):
            break  # implausible response curve (or a singular system): keep the estimate
        coef[:] = new
    # robust std of the calibrated residual g - B over the last kept samples, with
    # g = 255 k_c f^gamma from separable factors (no exp per sample): a row factor, a column
    # factor, the u v term as a geometric progression along each row, f^gamma from a table
    c0, c1, c2, c3, c4, c5, c6 = coef[0], coef[1], coef[2], coef[3], coef[4], coef[5], coef[6]
    powf = np.empty(256)
    for i in range(256):
        powf[i] = math.exp(c1 * log_lut[i])
    colf = np.empty(w)
    for col in range(0, w, stride):
        u = float(np.float32((col - 0.5 * (w - 1)) / hw)) if spatial else 0.0
        colf[col] = math.exp(c2 * u + c4 * float(np.float32(u * u)))
    nk = 0
    row = -1
    cross = np.empty(w)
    for q in range(n):
        r = sel_r[q]
        if r != row:
            row = r
            v = float(np.float32((r - 0.5 * (h - 1)) / hw)) if spatial else 0.0
            rowf = 255.0 * math.exp(c0 + c3 * v + c5 * float(np.float32(v * v)))
            u0 = float(np.float32((0 - 0.5 * (w - 1)) / hw)) if spatial else 0.0
            step = math.exp(c6 * v * (stride / hw))
            g = math.exp(c6 * v * u0)
            for col in range(0, w, stride):
                cross[col] = g
                g *= step
        if keep[q]:
            col = sel_c[q]
            g = rowf * colf[col] * cross[col] * powf[frame[r, col]]
            res[nk] = g - background[r, col]
            nk += 1
    if nk == 0:
        return True, coef, 0.0
    mid = median(res, nk, scratch)
    for q in range(nk):
        res[q] = abs(res[q] - mid)
    return True, coef, 1.4826 * median(res, nk, scratch)


@nb.njit(cache=True)
def calibrate_subtract(frame, background, c0, quad, gamma, delta, floor):
    """Eq (6) calibration fused with the eq-(7) difference and the shade candidates.

    Per pixel: the gain ``k_c = exp(c0 + q . (u, v, u^2, v^2, u v))`` (separable: a row
    factor, a column factor and the ``u v`` term as a geometric progression along each row),
    ``g = 255 k_c (I / 255)^gamma`` (256-entry table), the expected view capped at the
    calibrated value of a pixel of 250 (saturation), ``Z = |g - B| > delta`` and the shade
    candidates ``Z`` on expected floor.

    Args:
        frame: denoised uint8 frame.
        background: denoised uint8 expected view.
        c0: log gain at the image centre.
        quad: (5,) coefficients of ``u, v, u^2, v^2, u v``.
        gamma: the gamma coefficient.
        delta: the eq-(7) threshold, grey levels.
        floor: (h, w) bool, expected floor (shadows are only looked for there).

    Returns:
        ``(cal, bg_eff, fg, cand, first, last)``: float32 calibrated frame and capped expected
        view, uint8 0/255 foreground mask, bool shade candidates, and the first and last row
        holding a candidate (-1 when there is none).
    """
    h, w = frame.shape
    full_scale = np.float32(255.0)
    lut = np.empty(256, dtype=np.float32)
    g32 = np.float32(gamma)
    for i in range(256):
        lut[i] = np.float32(np.float32(i) / full_scale) ** g32
    cap_level = np.float32(np.float32(250.0) * np.float32(1.0 / 255.0)) ** g32
    hw = 0.5 * w
    ue = np.empty(w)
    for j in range(w):
        u = (j - 0.5 * (w - 1)) / hw
        ue[j] = math.exp(quad[0] * u + quad[2] * u * u)
    du = 1.0 / hw
    u0 = -0.5 * (w - 1) / hw
    thr = np.float32(delta)
    cal = np.empty((h, w), dtype=np.float32)
    bg_eff = np.empty((h, w), dtype=np.float32)
    fg = np.empty((h, w), dtype=np.uint8)
    cand = np.empty((h, w), dtype=np.bool_)
    first = -1
    last = -1
    for i in range(h):
        any_c = False
        v = (i - 0.5 * (h - 1)) / hw
        row_gain = 255.0 * math.exp(c0 + quad[1] * v + quad[3] * v * v)
        cross = math.exp(quad[4] * v * u0)
        step = math.exp(quad[4] * v * du)
        for j in range(w):
            k = np.float32(row_gain * ue[j] * cross)
            cross *= step
            g = lut[frame[i, j]] * k
            b = min(np.float32(background[i, j]), k * cap_level)
            cal[i, j] = g
            bg_eff[i, j] = b
            z = abs(g - b) > thr
            fg[i, j] = 255 if z else 0
            cz = z and floor[i, j]
            cand[i, j] = cz
            any_c |= cz
        if any_c:
            last = i
            if first < 0:
                first = i
    return cal, bg_eff, fg, cand, first, last


# ---------------------------------------------------------------------- blob geometry (eq 2)
@nb.njit(cache=True)
def level_profile(mask, x0, y0, hom):
    """Per-pixel level-view coordinates and per-level-column extent of a blob mask.

    The arithmetic of the numpy :func:`acodwa_env.perception.templates.level_profile_reference`
    (the homography applied to the lower and upper edge of every pixel, the extremes per level
    column, gaps interpolated), in one pass.

    Args:
        mask: (h, w) bool blob mask inside its bounding box.
        x0: image column of the box.
        y0: image row of the box.
        hom: 3x3 image-to-level homography.

    Returns:
        ``(ul, v_low, v_high, col0, bottom, top, count)``; ``count`` is empty for an empty mask.
    """
    h, w = mask.shape
    npx = 0
    for r in range(h):
        for c in range(w):
            if mask[r, c]:
                npx += 1
    ul = np.empty(npx)
    v_low = np.empty(npx)
    v_high = np.empty(npx)
    cols = np.empty(npx, dtype=np.int64)
    if npx == 0:
        e = np.empty(0)
        return ul, v_low, v_high, 0, e, e, np.empty(0, dtype=np.int64)
    h00, h01, h02 = hom[0, 0], hom[0, 1], hom[0, 2]
    h10, h11, h12 = hom[1, 0], hom[1, 1], hom[1, 2]
    h20, h21, h22 = hom[2, 0], hom[2, 1], hom[2, 2]
    k = 0
    cmin = np.int64(1 << 62)
    cmax = -cmin
    for r in range(h):
        for c in range(w):
            if mask[r, c]:
                u = c + float(x0)
                v = r + float(y0)
                vb = v + 0.5
                wb = h20 * u + h21 * vb + h22
                ul[k] = (h00 * u + h01 * vb + h02) / wb
                v_low[k] = (h10 * u + h11 * vb + h12) / wb
                vt = v - 0.5
                wt = h20 * u + h21 * vt + h22
                v_high[k] = (h10 * u + h11 * vt + h12) / wt
                col = np.int64(math.floor(ul[k]))
                cols[k] = col
                cmin = min(cmin, col)
                cmax = max(cmax, col)
                k += 1
    n = cmax - cmin + 1
    bottom = np.full(n, -np.inf)
    top = np.full(n, np.inf)
    count = np.zeros(n, dtype=np.int64)
    for q in range(npx):
        i = cols[q] - cmin
        bottom[i] = max(bottom[i], v_low[q])
        top[i] = min(top[i], v_high[q])
        count[i] += 1
    n_full = 0
    for i in range(n):
        n_full += count[i] > 0
    if n_full < n:  # resampling gaps of a connected blob: take the neighbours' values
        full = np.empty(n_full)
        fb = np.empty(n_full)
        ft = np.empty(n_full)
        j = 0
        for i in range(n):
            if count[i] > 0:
                full[j] = i
                fb[j] = bottom[i]
                ft[j] = top[i]
                j += 1
        for i in range(n):
            if count[i] == 0:
                bottom[i] = np.interp(float(i), full, fb)
                top[i] = np.interp(float(i), full, ft)
    return ul, v_low, v_high, cmin, bottom, top, count


# ---------------------------------------------------------------------- eq (8): edge feature
@nb.njit(cache=True, inline="always")
def _hog_into(img, out, off, bounds_c, bounds_s, n_bins, cell):
    """Gradient-orientation histogram of ``img`` into ``out[off:]``, L2-normalised.

    Sobel 3x3 gradients (reflect-101 border, like ``cv2.Sobel``), orientation folded to
    [0, pi) and binned by comparing with the bin boundary directions (the same bins as
    ``floor(atan2 mod pi / pi * n_bins)``), magnitudes summed per ``cell`` x ``cell`` cell.
    """
    h, w = img.shape
    ncx = w // cell
    ncy = h // cell
    size = ncx * ncy * n_bins
    for i in range(size):
        out[off + i] = 0.0
    acc = np.zeros(size)
    for r in range(h):
        r0 = r - 1 if r > 0 else 1
        r2 = r + 1 if r < h - 1 else h - 2
        for c in range(w):
            c0 = c - 1 if c > 0 else 1
            c2 = c + 1 if c < w - 1 else w - 2
            dxa = img[r0, c2] - img[r0, c0]
            dxb = img[r, c2] - img[r, c0]
            dxc = img[r2, c2] - img[r2, c0]
            gx = dxa + 2.0 * dxb + dxc
            dya = img[r2, c0] - img[r0, c0]
            dyb = img[r2, c] - img[r0, c]
            dyc = img[r2, c2] - img[r0, c2]
            gy = dya + 2.0 * dyb + dyc
            mag = math.sqrt(gx * gx + gy * gy)
            if mag == 0.0:
                continue
            if gy < 0 or (gy == 0 and gx < 0):
                gx = -gx
                gy = -gy
            b = 0
            if gy > 0:
                for q in range(bounds_c.size):
                    if bounds_c[q] * gy - bounds_s[q] * gx >= 0.0:
                        b += 1
            cy = r // cell
            cx = c // cell
            if cy < ncy and cx < ncx:
                acc[(cy * ncx + cx) * n_bins + b] += mag
    norm = 0.0
    for i in range(size):
        norm += acc[i] * acc[i]
    norm = math.sqrt(norm)
    if norm > 0:
        for i in range(size):
            out[off + i] = acc[i] / norm
    return size


@nb.njit(cache=True)
def edge_hog(eq, mcrop, n_bins, cell):
    """The eq-(8) feature of an equalised crop and its mask crop (both uint8, same shape).

    The background of the crop (mask below one half) is set to the mean of the blob pixels,
    then the gradient-orientation histograms of the masked crop and of the silhouette (the
    mask crop, 0-255) are concatenated, each L2-normalised, as in
    ``templates.edge_feature_reference``. Gradients are summed in float64 and the silhouette
    keeps its integer grey levels, so a gradient that is zero in exact arithmetic is zero here
    (the reference's float32 ``255 * (m / 255)`` leaves rounding residues whose sign can move
    a strong near-horizontal gradient between the first and the last orientation bin).
    """
    h, w = eq.shape
    img = np.empty((h, w))
    sil = np.empty((h, w))
    total = 0.0
    n_in = 0
    for r in range(h):
        for c in range(w):
            sil[r, c] = mcrop[r, c]
            if mcrop[r, c] >= 128:  # m = mcrop / 255 > 0.5
                total += eq[r, c]
                n_in += 1
    fill = float(np.float32(total / n_in)) if n_in else 128.0
    for r in range(h):
        for c in range(w):
            img[r, c] = eq[r, c] if mcrop[r, c] >= 128 else fill
    bounds_c = np.empty(n_bins - 1)
    bounds_s = np.empty(n_bins - 1)
    for q in range(n_bins - 1):
        phi = math.pi * (q + 1) / n_bins
        bounds_c[q] = math.cos(phi)
        bounds_s[q] = math.sin(phi)
    size = (w // cell) * (h // cell) * n_bins
    out = np.empty(2 * size, dtype=np.float32)
    _hog_into(img, out, 0, bounds_c, bounds_s, n_bins, cell)
    _hog_into(sil, out, size, bounds_c, bounds_s, n_bins, cell)
    return out


@nb.njit(cache=True)
def contact_points(col0, bottom, top, level_to_image, cx, cy, f, H, tan_a, cos_a, sin_a, fwd):
    """Robot-frame floor points (eq 2 + bearing) under the contact columns of a level profile.

    Contact columns are those at least half as tall as the tallest; each one's lowest level
    row is mapped back to the tilted image and placed on the floor with eq (2),
    ``d = H (f - h tan a) / (f tan a + h)``, and the bearing. The arithmetic of
    ``PinholeCamera.from_level`` and ``PinholeCamera.ground_point``; points at or above the
    horizon are dropped.

    Returns:
        (k, 2) points (X forward, Y left), m.
    """
    n = bottom.size
    hmax = -np.inf
    for i in range(n):
        hmax = max(hmax, bottom[i] - top[i])
    out = np.empty((n, 2))
    k = 0
    m = level_to_image
    for i in range(n):
        if not bottom[i] - top[i] >= 0.5 * hmax:
            continue
        ul = col0 + i + 0.5
        vl = bottom[i]
        wz = m[2, 0] * ul + m[2, 1] * vl + m[2, 2]
        u = (m[0, 0] * ul + m[0, 1] * vl + m[0, 2]) / wz
        v = (m[1, 0] * ul + m[1, 1] * vl + m[1, 2]) / wz
        h = v - cy
        den = f * tan_a + h
        if not den > 1e-9:
            continue
        d = H * (f - h * tan_a) / den
        a = (u - cx) / f
        b = (v - cy) / f
        lateral = -a * d / (cos_a - b * sin_a)
        x = d + fwd
        if math.isfinite(x) and math.isfinite(lateral):
            out[k, 0] = x
            out[k, 1] = lateral
            k += 1
    return out[:k]


# ---------------------------------------------------------------------- expected view: warp
def bilinear_table() -> np.ndarray:
    """OpenCV's fixed-point bilinear weights, (1024, 4) float32.

    For ``cv2.remap`` with ``CV_16SC2`` maps: 5 fraction bits per axis, row ``32 * fy + fx``.
    """
    one = np.float32(1.0)
    frac = np.arange(32, dtype=np.float32) * np.float32(1.0 / 32)
    t = np.stack([one - frac, frac], axis=1)  # (32, 2): weight of the lower and upper tap
    tab = np.empty((32, 32, 4), dtype=np.float32)
    for fy in range(32):
        for fx in range(32):
            tab[fy, fx] = (
                t[fy, 0] * t[fx, 0], t[fy, 0] * t[fx, 1], t[fy, 1] * t[fx, 0], t[fy, 1] * t[fx, 1]
            )  # fmt: skip
    return tab.reshape(1024, 4)


@nb.njit(cache=True)
def warp_expected(img, floor, map1, map2, wtab, near):
    """The tilted camera's view of a level view: ``255 clip(remap(img), 0, 1)`` and floor mask.

    The bilinear warp is ``cv2.remap(img, map1, map2, INTER_LINEAR)`` with its fixed-point
    weights and tap order (bit-exact; out-of-image taps read 0 as ``BORDER_CONSTANT``); the
    floor flag is sampled at the nearest level pixel. Nominal lighting: gain 1, no gradient,
    response gamma 1.

    Args:
        img: (hv, wv) float32 level-view radiance.
        floor: (hv, wv) uint8 level-view floor flag.
        map1: (h, w, 2) int16 integer tap positions (x, y).
        map2: (h, w) uint16 fraction index (``32 * fy + fx``).
        wtab: :func:`bilinear_table`.
        near: (h, w) flat index of the nearest level pixel (clipped to the view).

    Returns:
        ``(image, floor)``: (h, w) float32 in [0, 255] and (h, w) bool.
    """
    h, w = map2.shape
    sh, sw = img.shape
    flat = floor.reshape(-1)
    out = np.empty((h, w), dtype=np.float32)
    fl = np.empty((h, w), dtype=np.bool_)
    zero = np.float32(0.0)
    one = np.float32(1.0)
    full_scale = np.float32(255.0)
    for i in range(h):
        for j in range(w):
            x = np.int64(map1[i, j, 0])
            y = np.int64(map1[i, j, 1])
            wt = wtab[map2[i, j]]
            if x >= 0 and x + 1 < sw and y >= 0 and y + 1 < sh:
                v = (
                    img[y, x] * wt[0] + img[y, x + 1] * wt[1]
                    + img[y + 1, x] * wt[2] + img[y + 1, x + 1] * wt[3]
                )  # fmt: skip
            else:
                v00 = img[y, x] if 0 <= x < sw and 0 <= y < sh else zero
                v01 = img[y, x + 1] if 0 <= x + 1 < sw and 0 <= y < sh else zero
                v10 = img[y + 1, x] if 0 <= x < sw and 0 <= y + 1 < sh else zero
                v11 = img[y + 1, x + 1] if 0 <= x + 1 < sw and 0 <= y + 1 < sh else zero
                v = v00 * wt[0] + v01 * wt[1] + v10 * wt[2] + v11 * wt[3]
            out[i, j] = min(max(v, zero), one) * full_scale
            fl[i, j] = flat[near[i, j]] != 0
    return out, fl


# ---------------------------------------------------------------------- shade removal (eq 4)
@nb.njit(cache=True, inline="always")
def _reflect101(i, n):
    """OpenCV's default border: index ``i`` of a line of ``n`` mirrored without the edge."""
    if i < 0:
        return -i
    if i >= n:
        return 2 * n - 2 - i
    return i


@nb.njit(cache=True, inline="always")
def _row_sums(cal, bg_eff, ratio, r, ra, rad, c0, c1, out, slot):
    """Window sums along row ``r`` of f, b, q, f b, f^2, b^2, q^2 into ``out[:, slot, c0:c1]``."""
    w = cal.shape[1]
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = 0.0
    for d in range(c0 - rad - 1, c0 + rad):  # the window of column c0 - 1, slid right below
        cc = _reflect101(d, w)
        f = float(cal[r, cc])
        b = float(bg_eff[r, cc])
        q = float(ratio[r - ra, cc])
        s0 += f
        s1 += b
        s2 += q
        s3 += f * b
        s4 += f * f
        s5 += b * b
        s6 += q * q
    for c in range(c0, c1):
        cin = _reflect101(c + rad, w)
        cout = _reflect101(c - rad - 1, w)
        f = float(cal[r, cin])
        b = float(bg_eff[r, cin])
        q = float(ratio[r - ra, cin])
        fo = float(cal[r, cout])
        bo = float(bg_eff[r, cout])
        qo = float(ratio[r - ra, cout])
        s0 += f - fo
        s1 += b - bo
        s2 += q - qo
        s3 += f * b - fo * bo
        s4 += f * f - fo * fo
        s5 += b * b - bo * bo
        s6 += q * q - qo * qo
        out[0, slot, c] = s0
        out[1, slot, c] = s1
        out[2, slot, c] = s2
        out[3, slot, c] = s3
        out[4, slot, c] = s4
        out[5, slot, c] = s5
        out[6, slot, c] = s6


@nb.njit(cache=True)
def shade_remove(
    cal, bg_eff, fg, cand, r0, r1, ksize, ratio_min, ratio_max, ncc_min, ratio_cv, steps
):  # fmt: skip
    """Shade test of the candidates, its growth into the penumbra, and the kept foreground.

    The test of ``pipeline.shade_mask`` (ratio ``q = f / B`` in the band, and local NCC of
    ``f`` and ``B`` above ``ncc_min`` or a nearly constant ratio over a ``ksize`` window;
    window means in float64 from sliding row sums kept for the last ``ksize`` rows, OpenCV's
    reflect-101 border) evaluated at the candidate pixels of rows ``r0:r1`` only; then
    ``pipeline.grow_shade`` (up to ``steps`` 3 x 3 dilations into candidates whose ratio is
    in the band) as a breadth-first search from the shade; then ``Z`` without the shade.

    Args:
        cal: float32 calibrated frame.
        bg_eff: float32 capped expected view.
        fg: uint8 0/255 eq-(7) foreground.
        cand: bool shade candidates (foreground on expected floor), zero outside ``r0:r1``.
        r0: first row that holds candidates, less the window margin.
        r1: end (exclusive) of those rows, plus the margin.
        ksize: odd window side.
        ratio_min: lowest ``f / B`` taken as shade.
        ratio_max: highest ``f / B`` taken as shade.
        ncc_min: texture correlation above which a darker pixel is shade.
        ratio_cv: local ratio variation below which a darker pixel is shade.
        steps: growth steps.

    Returns:
        ``(shade, kept)``: bool shade mask and the uint8 foreground without it.
    """
    h, w = cal.shape
    rad = ksize // 2
    one = np.float32(1.0)
    lo32 = np.float32(ratio_min)
    hi32 = np.float32(ratio_max)
    ra = max(r0 - rad, 0)
    rb = min(r1 + rad, h)
    ratio = np.empty((rb - ra, w), dtype=np.float32)  # rows ra:rb
    for r in range(ra, rb):
        for c in range(w):
            ratio[r - ra, c] = (cal[r, c] + one) / (bg_eff[r, c] + one)
    # candidate columns per row, then the columns whose window sums each row must provide
    cl = np.full(h, w, dtype=np.int64)
    ch = np.full(h, -1, dtype=np.int64)
    for r in range(r0, r1):
        for c in range(w):
            if cand[r, c]:
                cl[r] = min(cl[r], c)
                ch[r] = c
    # ring buffer of the row sums of the last ksize rows (row r in slot r % ksize)
    ring = np.empty((7, ksize, w))
    have = np.full(ksize, -1, dtype=np.int64)
    shade = np.zeros((h, w), dtype=np.bool_)
    inv = 1.0 / (ksize * ksize)
    for r in range(r0, r1):
        if ch[r] < 0:
            continue
        for d in range(-rad, rad + 1):
            rr = _reflect101(r + d, h)
            slot = rr % ksize
            if have[slot] != rr:
                lo = w
                hi = -1
                for e in range(-rad, rad + 1):  # rows whose windows use row rr
                    r2 = _reflect101(rr + e, h)
                    if r0 <= r2 < r1 and ch[r2] >= 0:
                        lo = min(lo, cl[r2])
                        hi = max(hi, ch[r2])
                _row_sums(cal, bg_eff, ratio, rr, ra, rad, lo, hi + 1, ring, slot)
                have[slot] = rr
        for c in range(cl[r], ch[r] + 1):
            if not cand[r, c]:
                continue
            q = ratio[r - ra, c]
            if not (q >= lo32 and q <= hi32):
                continue
            m0 = m1 = m2 = m3 = m4 = m5 = m6 = 0.0
            for d in range(-rad, rad + 1):
                slot = _reflect101(r + d, h) % ksize
                m0 += ring[0, slot, c]
                m1 += ring[1, slot, c]
                m2 += ring[2, slot, c]
                m3 += ring[3, slot, c]
                m4 += ring[4, slot, c]
                m5 += ring[5, slot, c]
                m6 += ring[6, slot, c]
            mf = m0 * inv
            mb = m1 * inv
            mr = m2 * inv
            cov = m3 * inv - mf * mb
            vf = max(m4 * inv - mf * mf, 0.0)
            vb = max(m5 * inv - mb * mb, 0.0)
            vr = max(m6 * inv - mr * mr, 0.0)
            ncc = cov / (math.sqrt(vf * vb) + 4.0)
            flat = vr < (ratio_cv * mr) ** 2
            shade[r, c] = ncc > ncc_min or flat
    if steps > 0:
        # breadth-first growth: layer k holds the pixels added by the k-th dilation
        cap = (rb - ra) * w
        front = np.empty(cap, dtype=np.int64)
        nxt = np.empty(cap, dtype=np.int64)
        nf = 0
        for r in range(r0, r1):
            for c in range(w):
                if shade[r, c]:
                    front[nf] = r * w + c
                    nf += 1
        for _ in range(steps):
            nn = 0
            for k in range(nf):
                r = front[k] // w
                c = front[k] - r * w
                for rr in range(max(r - 1, ra), min(r + 2, rb)):
                    for cc in range(max(c - 1, 0), min(c + 2, w)):
                        if shade[rr, cc] or not cand[rr, cc]:
                            continue
                        q = ratio[rr - ra, cc]
                        if q >= lo32 and q <= hi32:
                            shade[rr, cc] = True
                            nxt[nn] = rr * w + cc
                            nn += 1
            if nn == 0:
                break
            front, nxt = nxt, front
            nf = nn
    kept = fg.copy()
    for r in range(ra, rb):
        for c in range(w):
            if shade[r, c]:
                kept[r, c] = 0
    return shade, kept


# ---------------------------------------------------------------------- merged blobs: cuts
@nb.njit(cache=True)
def row_extent(ys, ul, n_rows):
    """Lowest and highest level-view column of each row of a blob (inf / -inf: empty row).

    Args:
        ys: (k,) row (in the blob box) of each blob pixel.
        ul: (k,) level-view column of each pixel.
        n_rows: rows of the blob box.
    """
    lo = np.full(n_rows, np.inf)
    hi = np.full(n_rows, -np.inf)
    for q in range(ys.size):
        r = ys[q]
        lo[r] = min(lo[r], ul[q])
        hi[r] = max(hi[r], ul[q])
    return lo, hi


@nb.njit(cache=True)
def largest_part(mask, side, keep):
    """The largest 8-connected component of the blob pixels with ``side == keep``.

    The component ``cv2.connectedComponentsWithStats`` plus ``argmax`` of the areas would
    pick (components are numbered in raster order of their first pixel; the first of equal
    areas wins), cropped to its bounding box.

    Args:
        mask: (h, w) bool blob mask.
        side: (k,) bool per blob pixel, in raster order (``np.nonzero(mask)``).
        keep: which side to take.

    Returns:
        ``(part, x0, y0, area)``: the cropped bool mask and its offset in ``mask``.
    """
    h, w = mask.shape
    lab = np.zeros((h, w), dtype=np.int32)  # 0 background, -1 unvisited part pixel, else id
    q = 0
    for r in range(h):
        for c in range(w):
            if mask[r, c]:
                if side[q] == keep:
                    lab[r, c] = -1
                q += 1
    stack = np.empty(h * w, dtype=np.int64)
    best = 0
    best_area = 0
    n_id = 0
    for r in range(h):
        for c in range(w):
            if lab[r, c] != -1:
                continue
            n_id += 1
            lab[r, c] = n_id
            stack[0] = r * w + c
            top = 1
            area = 0
            while top > 0:
                top -= 1
                rr = stack[top] // w
                cc = stack[top] - rr * w
                area += 1
                for dr in range(max(rr - 1, 0), min(rr + 2, h)):
                    for dc in range(max(cc - 1, 0), min(cc + 2, w)):
                        if lab[dr, dc] == -1:
                            lab[dr, dc] = n_id
                            stack[top] = dr * w + dc
                            top += 1
            if area > best_area:
                best_area = area
                best = n_id
    if best == 0:
        return np.zeros((0, 0), dtype=np.bool_), 0, 0, 0
    r0, r1, c0, c1 = h, -1, w, -1
    for r in range(h):
        for c in range(w):
            if lab[r, c] == best:
                r0 = min(r0, r)
                r1 = max(r1, r)
                c0 = min(c0, c)
                c1 = max(c1, c)
    part = np.zeros((r1 - r0 + 1, c1 - c0 + 1), dtype=np.bool_)
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            part[r - r0, c - c0] = lab[r, c] == best
    return part, c0, r0, best_area
