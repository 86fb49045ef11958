"""Image stages of the obstacle-positioning pipeline, eqs (3)-(7), as small pure functions.

Order (each stage takes and returns plain arrays; :func:`segment` chains them):

1. :func:`denoise` -- median then mean filter, eq (3).
2. :func:`fit_photometric` + :func:`gamma_correct` -- light calibration, eq (6),
   ``g = k_c I^gamma``, with ``k_c`` and ``gamma`` fitted so that the frame matches the expected
   view (robust log-linear least squares; ``k_c`` may vary linearly across the image to absorb
   uneven lighting).
3. :func:`subtract_background` -- eq (7) with the printed condition corrected: a pixel is
   foreground (1) when ``|f - B| > delta`` (the paper prints ``< delta``, which marks the
   background).
4. :func:`shade_mask` -- shade removal (eq 4's purpose): foreground pixels that are a uniformly
   darker copy of the expected floor texture (ratio in a band, high local correlation) are cast
   shadows, not obstacles.
5. :func:`clean_mask` and :func:`find_blobs` -- morphology, contours, blob statistics.

:func:`equalize` (eqs 4-5, histogram enhancement) is used on obstacle crops before the edge
features of eq (8) (see :mod:`acodwa_env.perception.templates`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import AcodwaError
from acodwa_env.perception.config import PipelineConfig


class FrameError(AcodwaError, ValueError):
    """A camera frame of the wrong shape, dtype or content."""


def check_frame(frame: object, shape: tuple[int, int], name: str = "frame") -> NDArray[np.uint8]:
    """Validates a grey camera frame.

    Args:
        frame: the array to check.
        shape: expected (rows, columns).
        name: what to call it in error messages.

    Returns:
        The frame as a contiguous uint8 array.

    Raises:
        FrameError: if it is not a uint8 array of the configured shape.
    """
    if not isinstance(frame, np.ndarray):
        raise FrameError(f"{name} must be a numpy array, got {type(frame).__name__}")
    if frame.dtype != np.uint8:
        raise FrameError(
            f"{name} has dtype {frame.dtype}; pass uint8 grey levels 0-255 "
            "(e.g. np.clip(img, 0, 255).astype(np.uint8))"
        )
    if frame.shape != tuple(shape):
        raise FrameError(
            f"{name} has shape {frame.shape}, the camera is configured for {tuple(shape)} "
            "(rows, columns); resize it or change CameraConfig.width/height"
        )
    return np.ascontiguousarray(frame)


def denoise(img: NDArray[np.uint8], median_ksize: int = 3, mean_ksize: int = 3) -> NDArray:
    """Eq (3): ``g1 = med{I(x-k, y-l), (k, l) in U}`` then ``g2 = (1/m) sum g1`` over U.

    Args:
        img: uint8 grey image.
        median_ksize: odd side of the median template U (1 skips it).
        mean_ksize: side of the mean template (1 skips it).

    Returns:
        The filtered uint8 image.
    """
    import cv2

    out = cv2.medianBlur(img, median_ksize) if median_ksize > 1 else img
    return cv2.blur(out, (mean_ksize, mean_ksize)) if mean_ksize > 1 else out


@dataclass(frozen=True)
class Photometric:
    """Parameters of eq (6) fitted to one frame: ``k_c(u, v) = exp(c0 + q(u, v))``.

    Attributes:
        c0: log gain at the image centre.
        quad: coefficients of ``u, v, u^2, v^2, u v`` (normalised image coordinates).
        gamma: the gamma coefficient.
        sigma: robust std of the residual ``g - B`` over background pixels, grey levels.
    """

    c0: float
    quad: tuple[float, ...]
    gamma: float
    sigma: float

    def gain(self, shape: tuple[int, int]) -> NDArray[np.float32]:
        """The gain field ``k_c`` over an image of ``shape``."""
        q = tuple(self.quad) + (0.0,) * (5 - len(self.quad))
        u, v = _axes(shape)
        # c0 + a u + b v + c u^2 + d v^2 + e u v: a row term, a column term and an outer product
        row = q[0] * u + q[2] * u * u
        col = self.c0 + q[1] * v + q[3] * v * v
        log_k = col[:, None] + row[None, :] + q[4] * np.outer(v, u)
        return np.exp(log_k.astype(np.float32))


def _axes(shape: tuple[int, int]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    h, w = shape
    u = (np.arange(w, dtype=np.float64) - 0.5 * (w - 1)) / (0.5 * w)
    v = (np.arange(h, dtype=np.float64) - 0.5 * (h - 1)) / (0.5 * w)
    return u, v


def _coords(shape: tuple[int, int]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    h, w = shape
    u = (np.arange(w, dtype=np.float32) - 0.5 * (w - 1)) / (0.5 * w)
    v = (np.arange(h, dtype=np.float32) - 0.5 * (h - 1)) / (0.5 * w)
    return np.broadcast_to(u[None, :], shape), np.broadcast_to(v[:, None], shape)


#: Plausible range of the fitted gamma coefficient of eq (6).
GAMMA_RANGE = (0.3, 3.0)


def _terms(u: NDArray, v: NDArray) -> list[NDArray]:
    return [u, v, u * u, v * v, u * v]


def fit_photometric(
    frame: NDArray[np.uint8], background: NDArray[np.uint8], *, stride: int = 3,
    spatial: bool = True, n_iter: int = 4,
) -> Photometric:  # fmt: skip
    """Fits eq (6) so that ``k_c * frame**gamma`` matches the expected view.

    Least squares on ``log B = log k_c + gamma log f`` (plus quadratic terms in u, v when
    ``spatial``), over every ``stride``-th pixel that is neither dark nor saturated, iteratively
    trimming residuals beyond 2.5 robust sigmas (obstacles and shadows are outliers). Compiled
    (:func:`acodwa_env.perception.kernels.fit_photometric`); :func:`fit_photometric_reference`
    is the numpy version (the same estimator up to float rounding).

    Args:
        frame: denoised uint8 frame.
        background: denoised uint8 expected view.
        stride: pixel subsampling.
        spatial: let ``log k_c`` vary quadratically across the image (uneven lighting).
        n_iter: trimming iterations.

    Returns:
        The fitted parameters (identity if too few usable pixels).
    """
    from acodwa_env.perception import kernels

    ok, coef, sigma = kernels.fit_photometric(
        np.ascontiguousarray(frame), np.ascontiguousarray(background), int(stride),
        bool(spatial), int(n_iter), GAMMA_RANGE[0], GAMMA_RANGE[1],
    )  # fmt: skip
    if not ok:
        return Photometric(0.0, (), 1.0, float(sigma))
    quad = tuple(float(c) for c in coef[2:]) if spatial else ()
    return Photometric(float(coef[0]), quad, float(coef[1]), float(sigma))


def fit_photometric_reference(
    frame: NDArray[np.uint8], background: NDArray[np.uint8], *, stride: int = 3,
    spatial: bool = True, n_iter: int = 4,
) -> Photometric:  # fmt: skip
    """Numpy reference of :func:`fit_photometric` (the same eq-6 fit, slower).

    Takes the same arguments and returns the same :class:`Photometric` as
    :func:`fit_photometric`.
    """
    f = frame[::stride, ::stride].astype(np.float32)
    b = background[::stride, ::stride].astype(np.float32)
    u, v = _coords(frame.shape)
    u, v = u[::stride, ::stride], v[::stride, ::stride]
    ok = (f > 6) & (f < 249) & (b > 6) & (b < 249)
    if ok.sum() < 50:
        return Photometric(0.0, (), 1.0, float(np.std(f - b)))
    lf, lb = np.log(f[ok] / 255.0), np.log(b[ok] / 255.0)
    cols = [np.ones_like(lf), lf] + (_terms(u[ok], v[ok]) if spatial else [])
    a = np.stack(cols, axis=1).astype(np.float64)
    # Start from a pure gain (gamma 1) so that trimming cannot lock onto a flat subset.
    coef = np.zeros(a.shape[1])
    coef[0], coef[1] = float(np.median(lb - lf)), 1.0
    for _ in range(n_iter):
        res = lb - a @ coef
        thr = max(2.5 * 1.4826 * float(np.median(np.abs(res))), 0.06)
        keep = np.abs(res) < thr
        if keep.sum() < 30:
            break
        ak = a[keep]
        new = np.linalg.solve(ak.T @ ak + 1e-6 * np.eye(a.shape[1]), ak.T @ lb[keep])
        if not (GAMMA_RANGE[0] <= new[1] <= GAMMA_RANGE[1]):
            break  # implausible response curve: keep the previous estimate
        coef = new
    photo = Photometric(float(coef[0]), tuple(float(c) for c in coef[2:]), float(coef[1]), 0.0)
    g = 255.0 * np.exp(a @ coef)  # the calibrated frame at the fitted pixels
    r = (g - b[ok])[keep]
    sigma = float(1.4826 * np.median(np.abs(r - np.median(r)))) if r.size else 0.0
    return Photometric(photo.c0, photo.quad, photo.gamma, sigma)


def gamma_correct(
    img: NDArray, k_c: float | NDArray[np.float32] = 1.0, gamma: float = 1.0
) -> NDArray[np.float32]:
    """Eq (6): ``g = 255 * k_c * (I / 255)**gamma`` (float32, not clipped).

    Args:
        img: grey image, 0-255.
        k_c: gain, a scalar or a per-pixel field.
        gamma: the gamma coefficient.

    Returns:
        The corrected image.
    """
    k = np.float32(255.0) * np.asarray(k_c, dtype=np.float32)
    if isinstance(img, np.ndarray) and img.dtype == np.uint8:
        lut = np.power(np.arange(256, dtype=np.float32) / np.float32(255.0), np.float32(gamma))
        return (lut[img] * k).astype(np.float32, copy=False)
    x = np.asarray(img, dtype=np.float32) * np.float32(1.0 / 255.0)
    return (k * np.power(x, np.float32(gamma))).astype(np.float32)


def equalize(img: NDArray[np.uint8], clip: float = 0.0) -> NDArray[np.uint8]:
    """Eqs (4)-(5): histogram equalisation ``g_z = 255 * G(R)``.

    ``G`` is the normalised cumulative grey histogram ``f_sum(I / m)`` evaluated at the pixel
    value ``R``; ``clip > 0`` uses CLAHE (clip limit, 8x8 tiles) instead of the global one.
    """
    import cv2

    if clip > 0:
        clahe = _CLAHE.get(clip)
        if clahe is None:
            clahe = _CLAHE[clip] = cv2.createCLAHE(clipLimit=clip, tileGridSize=(8, 8))
        return np.asarray(clahe.apply(img), dtype=np.uint8)
    return np.asarray(cv2.equalizeHist(img), dtype=np.uint8)


_CLAHE: dict[float, Any] = {}  # one CLAHE object per clip limit (creating one costs more)


def subtract_background(frame: NDArray, background: NDArray, delta: float) -> NDArray[np.uint8]:
    """Eq (7), corrected: ``Z = 1 where |f - B| > delta`` else 0 (uint8 0/255 mask)."""
    diff = np.abs(frame.astype(np.float32) - background.astype(np.float32))
    return np.where(diff > delta, 255, 0).astype(np.uint8)


def shade_mask(
    frame: NDArray, background: NDArray, *, ratio_min: float, ratio_max: float,
    ncc_min: float, ratio_cv: float = 0.06, ksize: int = 7,
) -> NDArray[np.bool_]:  # fmt: skip
    """Pixels that look like a cast shadow on the expected view (shade removal, eq 4).

    A shadow darkens the floor by a roughly constant factor and keeps its texture: the ratio
    ``f / B`` lies in ``[ratio_min, ratio_max]`` and, over a ``ksize`` window, either the
    normalised cross-correlation of ``f`` and ``B`` exceeds ``ncc_min`` or the ratio is nearly
    constant (coefficient of variation below ``ratio_cv``). Dark obstacles stay foreground
    because their ratio falls below ``ratio_min``.
    """
    import cv2

    f = np.asarray(frame, dtype=np.float32)
    b = np.asarray(background, dtype=np.float32)
    ratio = (f + 1.0) / (b + 1.0)
    k = (ksize, ksize)
    mf, mb, mr = cv2.blur(f, k), cv2.blur(b, k), cv2.blur(ratio, k)
    cov = cv2.blur(f * b, k) - mf * mb
    vf = np.maximum(cv2.blur(f * f, k) - mf * mf, 0.0)
    vb = np.maximum(cv2.blur(b * b, k) - mb * mb, 0.0)
    vr = np.maximum(cv2.blur(ratio * ratio, k) - mr * mr, 0.0)
    ncc = cov / (np.sqrt(vf * vb) + 4.0)
    flat = vr < (ratio_cv * mr) ** 2
    return (ratio >= ratio_min) & (ratio <= ratio_max) & ((ncc > ncc_min) | flat)


def grow_shade(
    shade: NDArray[np.bool_], cand: NDArray[np.bool_], frame: NDArray, background: NDArray,
    ratio_min: float, ratio_max: float, steps: int,
) -> NDArray[np.bool_]:  # fmt: skip
    """Grows the shade seeds into neighbouring candidates that are darker than ``B``.

    The penumbra and the outline of a cast shadow fail the texture test (the ratio ``f / B``
    changes there) and would stay as thin strips attached to the obstacle's base; candidate
    pixels (foreground on expected floor) with ``ratio_min <= f / B <= ratio_max`` reached from the
    shade within ``steps`` 3x3 dilations are shade too. Dark obstacles (ratio below
    ``ratio_min``) and bright ones stop the growth.
    """
    import cv2

    ratio = (np.asarray(frame, np.float32) + 1.0) / (np.asarray(background, np.float32) + 1.0)
    allowed = (cand & (ratio >= ratio_min) & (ratio <= ratio_max)).astype(np.uint8)
    cur = shade.astype(np.uint8)
    kernel = np.ones((3, 3), np.uint8)
    for _ in range(steps):
        nxt = np.asarray(cv2.dilate(cur, kernel), dtype=np.uint8) & allowed | cur
        if np.array_equal(nxt, cur):
            break
        cur = nxt
    return cur.astype(bool)


def clean_mask(
    mask: NDArray[np.uint8], open_ksize: int = 3, close_ksize: int = 5, vclose: int = 0
) -> NDArray:
    """Opening removes speckle, closing fills texture holes inside obstacles.

    ``vclose > 1`` adds a closing with a ``1 x vclose`` vertical kernel: obstacles stand
    upright, so parts stacked in one column (a worker's legs and vest, split by a stripe that
    matches the background) are joined without merging side-by-side obstacles.
    """
    import cv2

    out: NDArray[Any] = mask
    if open_ksize > 1:
        out = cv2.morphologyEx(out, cv2.MORPH_OPEN, np.ones((open_ksize, open_ksize), np.uint8))
    if close_ksize > 1:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close_ksize, close_ksize))
        out = cv2.morphologyEx(out, cv2.MORPH_CLOSE, k)
    if vclose > 1:
        out = cv2.morphologyEx(out, cv2.MORPH_CLOSE, np.ones((vclose, 1), np.uint8))
    return out


@dataclass(frozen=True)
class Blob:
    """One connected foreground region.

    Attributes:
        x, y, w, h: bounding box, pixels.
        area: pixel count.
        mask: (h, w) bool mask inside the bounding box.
        contour: (k, 2) outer contour points (u, v).
        bottom: (w,) lowest foreground row of each column of the box (-1 where empty).
        truncated: the blob touches the left, right or bottom image border.
    """

    x: int
    y: int
    w: int
    h: int
    area: int
    mask: NDArray[np.bool_]
    contour: NDArray[np.int32]
    bottom: NDArray[np.int64]
    truncated: bool


def find_blobs(mask: NDArray[np.uint8], min_area: int) -> list[Blob]:
    """External contours of the cleaned mask, filled, as :class:`Blob` records (area >= min)."""
    import cv2

    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    blobs: list[Blob] = []
    for c in contours:
        x, y, w, h = cv2.boundingRect(c)
        if w * h < min_area:
            continue
        sub = np.zeros((h, w), np.uint8)
        cv2.drawContours(sub, [c - np.array([x, y])], -1, 1, thickness=-1)
        blob = make_blob(sub.astype(bool), x, y, mask.shape, c.reshape(-1, 2).astype(np.int32))
        if blob.area >= min_area:
            blobs.append(blob)
    return blobs


def make_blob(
    m: NDArray[np.bool_], x: int, y: int, shape: tuple[int, int],
    contour: NDArray[np.int32] | None = None,
) -> Blob:  # fmt: skip
    """A :class:`Blob` from its box mask ``m`` at ``(x, y)`` in an image of ``shape``.

    Without ``contour`` the mask is cropped to its bounding box and its outer contour traced.
    """
    import cv2

    if contour is None:
        rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
        if rows.size == 0:
            return Blob(
                x, y, 0, 0, 0, m[:0, :0], np.zeros((0, 2), np.int32), np.zeros(0, np.int64), False
            )
        m = m[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
        x, y = x + int(cols[0]), y + int(rows[0])
        cs, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        contour = (max(cs, key=len).reshape(-1, 2) + np.array([x, y], np.int32)).astype(np.int32)
    h, w = m.shape
    any_col = m.any(axis=0)
    bottom = np.where(any_col, h - 1 - np.argmax(m[::-1], axis=0), -1) + np.where(any_col, y, 0)
    trunc = x <= 0 or x + w >= shape[1] or y + h >= shape[0]
    return Blob(x, y, w, h, int(np.count_nonzero(m)), m, contour, bottom, trunc)


@dataclass(frozen=True)
class Segmentation:
    """Every intermediate image of :func:`segment` (for tests and documentation figures)."""

    denoised: NDArray[np.uint8]
    background: NDArray[np.uint8]
    photometric: Photometric
    calibrated: NDArray[np.float32]
    foreground: NDArray[np.uint8]
    shade: NDArray[np.bool_]
    mask: NDArray[np.uint8]
    blobs: list[Blob]
    delta: float


def segment(
    frame: NDArray[np.uint8], expected: NDArray[np.uint8], cfg: PipelineConfig,
    floor: NDArray[np.bool_] | None = None, background: NDArray[np.uint8] | None = None,
) -> Segmentation:  # fmt: skip
    """Runs eqs (3), (6), (7), shade removal and morphology on a frame.

    The eq-(6) fit, the calibration with the eq-(7) difference and the shade removal are
    compiled kernels (:func:`fit_photometric`,
    :func:`acodwa_env.perception.kernels.calibrate_subtract`,
    :func:`acodwa_env.perception.kernels.shade_remove`); :func:`segment_reference` is the
    numpy version of the same stages (equal up to float rounding in the window statistics).

    Args:
        frame: uint8 camera frame.
        expected: uint8 expected view of the static map from the same pose (eq 7's B).
        cfg: pipeline parameters.
        floor: where the expected view shows floor (shadows are only looked for there);
            None: everywhere.
        background: the denoised expected view if already computed (it depends on the pose
            only); None denoises ``expected``.

    Returns:
        All intermediate results and the blobs.
    """
    from acodwa_env.perception import kernels

    den = denoise(frame, cfg.median_ksize, cfg.mean_ksize)
    bg = denoise(expected, cfg.median_ksize, cfg.mean_ksize) if background is None else background
    photo = fit_photometric(den, bg, stride=cfg.fit_stride)
    delta = max(cfg.delta, cfg.delta_sigmas * photo.sigma)
    quad = np.zeros(5)
    quad[: len(photo.quad)] = photo.quad
    on_floor = np.ones(den.shape, dtype=bool) if floor is None else floor
    cal, bg_eff, fg, cand, first, last = kernels.calibrate_subtract(
        den, bg, photo.c0, quad, photo.gamma, delta, on_floor
    )
    if first >= 0:  # shade test only on the rows that hold candidates (plus the window)
        r0, r1 = max(first - 4, 0), min(last + 5, fg.shape[0])
        shade, kept = kernels.shade_remove(
            cal, bg_eff, fg, cand, r0, r1, 5, cfg.shadow_ratio_min, cfg.shadow_ratio_max,
            cfg.shadow_ncc, cfg.shadow_ratio_cv, cfg.shadow_grow,
        )  # fmt: skip
    else:
        shade, kept = np.zeros(fg.shape, dtype=bool), fg
    mask = clean_mask(kept, cfg.open_ksize, cfg.close_ksize, cfg.vclose_ksize)
    return Segmentation(den, bg, photo, cal, fg, shade, mask, find_blobs(mask, cfg.min_area), delta)


def segment_reference(
    frame: NDArray[np.uint8], expected: NDArray[np.uint8], cfg: PipelineConfig,
    floor: NDArray[np.bool_] | None = None, background: NDArray[np.uint8] | None = None,
) -> Segmentation:  # fmt: skip
    """Numpy reference of :func:`segment` (the previous implementation, for comparison).

    Takes the same arguments and returns the same :class:`Segmentation` as :func:`segment`.
    """
    den = denoise(frame, cfg.median_ksize, cfg.mean_ksize)
    bg = denoise(expected, cfg.median_ksize, cfg.mean_ksize) if background is None else background
    photo = fit_photometric_reference(den, bg, stride=cfg.fit_stride)
    gain = photo.gain(den.shape)
    cal = gamma_correct(den, gain, photo.gamma)
    delta = max(cfg.delta, cfg.delta_sigmas * photo.sigma)
    # Where the camera saturated, the frame cannot exceed the calibrated value of 255.
    bg_eff = np.minimum(bg.astype(np.float32), gamma_correct(np.float32(250.0), gain, photo.gamma))
    fg = subtract_background(cal, bg_eff, delta)
    shade = np.zeros(fg.shape, dtype=bool)
    cand = fg > 0 if floor is None else (fg > 0) & floor
    rows = np.flatnonzero(cand.any(axis=1))
    if rows.size:  # shade test only on the rows that hold candidates (plus the window)
        r0, r1 = max(int(rows[0]) - 4, 0), min(int(rows[-1]) + 5, fg.shape[0])
        shade[r0:r1] = cand[r0:r1] & shade_mask(
            cal[r0:r1], bg_eff[r0:r1], ratio_min=cfg.shadow_ratio_min,
            ratio_max=cfg.shadow_ratio_max, ncc_min=cfg.shadow_ncc, ratio_cv=cfg.shadow_ratio_cv,
            ksize=5,
        )  # fmt: skip
        if cfg.shadow_grow > 0 and shade.any():
            shade = grow_shade(
                shade,
                cand,
                cal,
                bg_eff,
                cfg.shadow_ratio_min,
                cfg.shadow_ratio_max,
                cfg.shadow_grow,
            )
    kept = np.where(shade, 0, fg).astype(np.uint8)
    mask = clean_mask(kept, cfg.open_ksize, cfg.close_ksize, cfg.vclose_ksize)
    return Segmentation(den, bg, photo, cal, fg, shade, mask, find_blobs(mask, cfg.min_area), delta)
