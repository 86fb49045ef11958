"""Edge-feature templates and cosine-similarity matching, eq (8).

Each blob is described by an edge feature ``tau_T``: the obstacle image is cut out in a *metric*
window (1.4 m wide, 2.0 m tall, standing on the blob's ground contact point, scaled by the eq (2)
distance so that size and shape are comparable across ranges), enhanced by histogram
equalisation (eqs 4-5), masked to the blob (the background is set to the blob mean, so its edges
do not leak in), and summarised by a histogram of gradient orientations on a grid of cells (a
HOG without block normalisation) concatenated with the orientation histogram of the blob's
silhouette. Eq (8) compares it with each class template ``tau_B(i)``:

    zeta(i) = tau_T . tau_B(i) / (||tau_T|| ||tau_B(i)||),

taking the best template of each class; the class with the highest ``zeta`` wins if it exceeds
``zeta_0``. Templates are built from clean renders of each class at several ranges and headings
(:func:`build_templates`); the same renders calibrate, per class, the offset from the visible
ground contact to the object's centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.perception.camera import PinholeCamera
from acodwa_env.perception.pipeline import Blob, equalize

WINDOW_M = (1.4, 2.0)  # metric window (width, height), m
PATCH = (24, 32)  # resampled patch (width, height), px
CELL = 4  # HOG cell, px
N_BINS = 6


@dataclass(frozen=True)
class TemplateSet:
    """Per-class edge templates ``tau_B`` (eq 8) and contact-to-centre offsets.

    Attributes:
        classes: class names.
        features: (n, d) unit-norm template features.
        labels: (n,) class index of each template.
        centre_offset: (n_classes,) range from the mean ground-contact point to the centre, m.
        height_range: (n_classes, 2) lowest and highest apparent height (:func:`apparent_height`)
            of each class on the template renders, m; None: no size check.
    """

    classes: tuple[str, ...]
    features: NDArray[np.float32]
    labels: NDArray[np.int64]
    centre_offset: NDArray[np.float64]
    height_range: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        if self.features.ndim != 2 or self.features.shape[0] == 0:
            raise ConfigError(
                "the template set is empty; build one with build_templates(camera_config) "
                "or pass templates=None to let Perception build it"
            )
        if self.labels.shape != (self.features.shape[0],):
            raise ConfigError(
                f"template labels have shape {self.labels.shape}, expected "
                f"({self.features.shape[0]},): one class index per template"
            )
        missing = set(range(len(self.classes))) - set(self.labels.tolist())
        if missing:
            names = [self.classes[i] for i in sorted(missing)]
            raise ConfigError(f"no template for classes {names}; add renders of each class")

    def similarities(self, feature: NDArray[np.float32]) -> NDArray[np.float64]:
        """Eq (8): the best cosine similarity of ``feature`` to each class, (n_classes,)."""
        norm = float(np.linalg.norm(feature))
        sims = self.features @ (feature / norm) if norm > 0 else np.zeros(self.labels.size)
        out = np.full(len(self.classes), -1.0)
        np.maximum.at(out, self.labels, sims.astype(np.float64))
        return out

    def classify(
        self, feature: NDArray[np.float32], zeta0: float, height: float | None = None,
        tolerance: float = 0.25,
    ) -> tuple[int, float]:  # fmt: skip
        """Class index (-1 if every ``zeta(i) <= zeta0``) and its similarity.

        With ``height`` (the blob's :func:`apparent_height`, m) and a ``height_range``, classes
        whose template heights, widened by ``tolerance`` (relative), exclude it are not
        candidates: a blob twice a robot's height is not a robot, however similar its edges.
        """
        sims = self.similarities(feature)
        if height is not None and self.height_range is not None:
            lo = self.height_range[:, 0] * (1.0 - tolerance)
            hi = self.height_range[:, 1] * (1.0 + tolerance)
            sims = np.where((height >= lo) & (height <= hi), sims, -1.0)
        best = int(np.argmax(sims))
        return (best if sims[best] > zeta0 else -1), float(sims[best])


@dataclass(frozen=True)
class LevelProfile:
    """A blob seen in the *level* view, where every world vertical is one column.

    The camera is tilted, so upright obstacles lean in the image (the more so the farther from
    the image centre); undoing the tilt (a rotation homography) makes column-wise ground-contact
    analysis exact for vertical prisms.

    Attributes:
        ul, v_low, v_high: per blob pixel, level-view column and the rows of its lower and
            upper edges.
        col0: level column of ``bottom[0]``.
        bottom, top: (n_cols,) lowest and highest level row of each level column (the
            resampling gaps of the connected blob interpolated).
        count: (n_cols,) pixels per level column.
    """

    ul: NDArray[np.float64]
    v_low: NDArray[np.float64]
    v_high: NDArray[np.float64]
    col0: int
    bottom: NDArray[np.float64]
    top: NDArray[np.float64]
    count: NDArray[np.int64]

    @property
    def height(self) -> NDArray[np.float64]:
        """Vertical extent of each level column, px (0 where empty)."""
        return self.bottom - self.top

    def contact_columns(self) -> NDArray[np.intp]:
        """Indices of the columns at least half as tall as the tallest (ground contacts)."""
        h = self.height
        return np.flatnonzero(h >= 0.5 * h.max())


def level_profile(blob: Blob, camera: PinholeCamera) -> LevelProfile | None:
    """The :class:`LevelProfile` of a blob (None for an empty blob).

    Compiled (:func:`acodwa_env.perception.kernels.level_profile`); the same arrays as
    :func:`level_profile_reference`.
    """
    from acodwa_env.perception import kernels

    ul, v_low, v_high, col0, bottom, top, count = kernels.level_profile(
        blob.mask, blob.x, blob.y, camera.image_to_level
    )
    if count.size == 0:
        return None
    return LevelProfile(ul, v_low, v_high, int(col0), bottom, top, count)


def level_profile_reference(blob: Blob, camera: PinholeCamera) -> LevelProfile | None:
    """Numpy reference of :func:`level_profile` (the same arrays)."""
    ys, xs = np.nonzero(blob.mask)
    if xs.size == 0:
        return None
    u = xs + float(blob.x)
    v = ys + float(blob.y)
    ul, v_low = camera.to_level(u, v + 0.5)  # the pixel's lower edge
    _, v_high = camera.to_level(u, v - 0.5)
    col = np.floor(ul).astype(np.int64)
    col0 = int(col.min())
    idx = col - col0
    n = int(idx.max()) + 1
    bottom = np.full(n, -np.inf)
    top = np.full(n, np.inf)
    np.maximum.at(bottom, idx, v_low)
    np.minimum.at(top, idx, v_high)
    count = np.bincount(idx, minlength=n)
    empty = count == 0
    if empty.any():  # resampling gaps of a connected blob: take the neighbours' values
        full = np.flatnonzero(~empty)
        gaps = np.flatnonzero(empty)
        bottom[gaps] = np.interp(gaps, full, bottom[full])
        top[gaps] = np.interp(gaps, full, top[full])
    return LevelProfile(ul, v_low, v_high, col0, bottom, top, count)


def apparent_height(profile: LevelProfile, camera: PinholeCamera) -> float:
    """Height of the blob's tallest level column in metres at its ground-contact depth."""
    cols = profile.contact_columns()
    v_b = float(np.max(profile.bottom[cols]))
    if v_b <= camera.cy + 1e-6:
        return math.inf
    return float(profile.height.max()) * camera.H / (v_b - camera.cy)


def contact_points(
    blob: Blob, camera: PinholeCamera, profile: LevelProfile | None = None
) -> NDArray[np.float64]:
    """Robot-frame floor points (eq 2 + bearing) under the lowest pixel of each vertical line.

    The blob is analysed in the level view (:class:`LevelProfile`), one column per world
    vertical; only columns at least half as tall as the blob's tallest count (a cast shadow
    that survived shade removal is a thin strip on the floor and would pull the contact
    nearer, and the leaning outline of a tall obstacle is not a floor contact). Each contact is
    mapped back to the tilted image and placed on the floor with eq (2).
    """
    from acodwa_env.perception import kernels

    prof = profile if profile is not None else level_profile(blob, camera)
    if prof is None:
        return np.zeros((0, 2))
    return kernels.contact_points(
        prof.col0, prof.bottom, prof.top, camera.level_to_image, camera.cx, camera.cy,
        camera.f, camera.H, math.tan(camera.alpha), math.cos(camera.alpha),
        math.sin(camera.alpha), camera.config.mount_forward,
    )  # fmt: skip


def contact_points_reference(
    blob: Blob, camera: PinholeCamera, profile: LevelProfile | None = None
) -> NDArray[np.float64]:
    """Numpy reference of :func:`contact_points` (the same points)."""
    prof = profile if profile is not None else level_profile(blob, camera)
    if prof is None:
        return np.zeros((0, 2))
    cols = prof.contact_columns()
    u, v = camera.from_level(prof.col0 + cols + 0.5, prof.bottom[cols])
    pts = camera.ground_point(u, v)
    return pts[np.isfinite(pts).all(axis=1)]


def edge_feature(
    image: NDArray[np.uint8], blob: Blob, camera: PinholeCamera, clahe_clip: float = 2.0,
    profile: LevelProfile | None = None,
) -> NDArray[np.float32] | None:  # fmt: skip
    """The edge feature ``tau_T`` of a blob (see the module docstring), or None.

    The metric window is an upright rectangle of the level view (so obstacles do not lean),
    sampled from the tilted frame with one perspective warp; the masking and the two
    gradient-orientation histograms are one compiled pass
    (:func:`acodwa_env.perception.kernels.edge_hog`; :func:`edge_feature_reference` is the
    numpy version, equal up to float rounding at bin boundaries).

    Args:
        image: denoised uint8 frame.
        blob: the blob.
        camera: the camera (for the metric window).
        clahe_clip: CLAHE clip limit of the eqs (4)-(5) enhancement.
        profile: the blob's :class:`LevelProfile` if already computed.

    Returns:
        A unit-norm float32 vector, or None if the blob has no ground contact below the horizon.
    """
    from acodwa_env.perception import kernels

    prof = profile if profile is not None else level_profile(blob, camera)
    crops = _patch_crops(image, blob, camera, prof)
    if crops is None:
        return None
    crop, mcrop = crops
    return kernels.edge_hog(equalize(crop, clahe_clip), mcrop, N_BINS, CELL)


def _patch_crops(
    image: NDArray[np.uint8], blob: Blob, camera: PinholeCamera, prof: LevelProfile | None
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]] | None:
    """The blob's image and mask patches, PATCH pixels over WINDOW_M metres at its contact depth.

    Returns:
        ``(crop, mask_crop)`` as uint8 arrays, or None without a ground contact below the horizon.
    """
    import cv2

    if prof is None:
        return None
    cols = prof.contact_columns()
    v_b = float(np.max(prof.bottom[cols]))
    if v_b <= camera.cy + 1e-6:
        return None
    scale = (v_b - camera.cy) / camera.H  # level-view pixels per metre at the contact depth
    w_px, h_px = WINDOW_M[0] * scale, WINDOW_M[1] * scale
    cu = prof.col0 + 0.5 * prof.count.size
    top = v_b + 0.05 * scale - h_px
    k = int(min(max(round(w_px / PATCH[0]), 1), 4))  # supersampling before INTER_AREA
    pw, ph = PATCH[0] * k, PATCH[1] * k
    # patch pixel -> level view -> tilted image
    a = np.array([[w_px / pw, 0.0, cu - 0.5 * w_px], [0.0, h_px / ph, top], [0.0, 0.0, 1.0]])
    m_img = camera.level_to_image @ a
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    crop = cv2.warpPerspective(image, m_img, (pw, ph), flags=flags, borderMode=cv2.BORDER_REPLICATE)
    shift = np.array([[1.0, 0.0, -blob.x], [0.0, 1.0, -blob.y], [0.0, 0.0, 1.0]])
    mcrop = cv2.warpPerspective(
        blob.mask.astype(np.uint8) * 255, shift @ m_img, (pw, ph), flags=flags,
        borderMode=cv2.BORDER_CONSTANT, borderValue=0,
    )  # fmt: skip
    if k > 1:
        crop = cv2.resize(crop, PATCH, interpolation=cv2.INTER_AREA)
        mcrop = cv2.resize(mcrop, PATCH, interpolation=cv2.INTER_AREA)
    return np.asarray(crop, dtype=np.uint8), np.asarray(mcrop, dtype=np.uint8)


def edge_feature_reference(
    image: NDArray[np.uint8], blob: Blob, camera: PinholeCamera, clahe_clip: float = 2.0,
    profile: LevelProfile | None = None,
) -> NDArray[np.float32] | None:  # fmt: skip
    """Numpy reference of :func:`edge_feature` (the previous implementation)."""
    import cv2

    prof = profile if profile is not None else level_profile_reference(blob, camera)
    crops = _patch_crops(image, blob, camera, prof)
    if crops is None:
        return None
    crop, mcrop = crops
    m = mcrop.astype(np.float32) * np.float32(1.0 / 255.0)
    # a new CLAHE object per call, as the previous implementation (equalize caches one)
    eq = cv2.createCLAHE(clipLimit=clahe_clip, tileGridSize=(8, 8)).apply(crop)
    eq = eq.astype(np.float32)
    inside = m > 0.5
    fill = float(eq[inside].mean()) if inside.any() else 128.0
    img = np.where(inside, eq, np.float32(fill))
    return np.concatenate([_hog(img), _hog(255.0 * m)]).astype(np.float32)


def _hog(img: NDArray[np.float32]) -> NDArray[np.float32]:
    """Numpy reference of the gradient-orientation histogram of ``kernels.edge_hog``."""
    import cv2

    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3)
    mag = np.sqrt(gx * gx + gy * gy)
    ang = np.mod(np.arctan2(gy, gx), np.pi)
    b = np.minimum((ang / np.pi * N_BINS).astype(np.int64), N_BINS - 1)
    h, w = img.shape
    cy, cx = np.arange(h) // CELL, np.arange(w) // CELL
    idx = (cy[:, None] * (w // CELL) + cx[None, :]) * N_BINS + b
    hist = np.bincount(
        idx.ravel(), weights=mag.ravel(), minlength=(h // CELL) * (w // CELL) * N_BINS
    )
    n = float(np.linalg.norm(hist))
    return (hist / n if n > 0 else hist).astype(np.float32)


def build_templates(
    camera_config: object | None = None,
    *,
    pipeline_config: object | None = None,
    ranges: tuple[float, ...] = (2.0, 2.8, 3.8, 5.0, 6.5, 8.0),
    n_headings: int = 8,
    method: str = "kernel",
) -> TemplateSet:
    """Renders every class on an open floor and collects templates ``tau_B(i)`` (eq 8).

    Args:
        camera_config: the robot camera (:class:`CameraConfig` or mapping); None: defaults.
        pipeline_config: pipeline parameters (:class:`PipelineConfig` or mapping).
        ranges: object distances from the robot, m.
        n_headings: object headings per range (evenly spaced over a half turn).
        method: ``"kernel"`` (compiled stages) or ``"reference"`` (numpy), as in
            :class:`~acodwa_env.perception.detection.Perception`.

    Returns:
        The template set, with contact-to-centre offsets calibrated on the same renders.
    """
    from acodwa_env.layouts.loaders import parse_ascii
    from acodwa_env.perception.config import (
        CameraConfig,
        LightingConfig,
        PipelineConfig,
        make_config,
    )
    from acodwa_env.perception.pipeline import segment, segment_reference
    from acodwa_env.perception.render import Renderer
    from acodwa_env.perception.scene import CLASSES, make_object

    reference = method == "reference"
    seg_fn = segment_reference if reference else segment
    prof_fn = level_profile_reference if reference else level_profile
    feat_fn = edge_feature_reference if reference else edge_feature
    contact_fn = contact_points_reference if reference else contact_points
    cam_cfg = make_config(CameraConfig, camera_config)  # type: ignore[arg-type]
    pcfg = make_config(PipelineConfig, pipeline_config)  # type: ignore[arg-type]
    clean = cam_cfg.model_copy(update={"noise_std": 0.0})
    layout = parse_ascii("\n".join(["." * 24] * 24), name="open_templates")
    renderer = Renderer(layout, clean, walls=False)
    camera = renderer.camera
    pose = (2.0, 12.0, 0.0)
    light = LightingConfig(shadows=False)
    feats: list[NDArray[np.float32]] = []
    labels: list[int] = []
    offsets: list[list[float]] = [[] for _ in CLASSES]
    heights: list[list[float]] = [[] for _ in CLASSES]
    for ci, name in enumerate(CLASSES):
        for r in ranges:
            for k in range(n_headings):
                th = math.pi * k / n_headings
                obj = make_object(name, pose[0] + r, pose[1], th)
                fr = renderer.render(pose, [obj], lighting=light, method=method)
                seg = seg_fn(fr.image, fr.expected, pcfg)
                if not seg.blobs:
                    continue
                blob = max(seg.blobs, key=lambda b: b.area)
                prof = prof_fn(blob, camera)
                if prof is None:
                    continue
                f = feat_fn(seg.denoised, blob, camera, pcfg.clahe_clip, prof)
                pts = contact_fn(blob, camera, prof)
                if f is None or pts.size == 0:
                    continue
                heights[ci].append(apparent_height(prof, camera))
                feats.append(f / max(float(np.linalg.norm(f)), 1e-9))
                labels.append(ci)
                offsets[ci].append(r - float(np.hypot(*pts.mean(axis=0))))
    if not feats:
        raise ConfigError("no template could be rendered; check the camera configuration")
    centre = np.array([float(np.median(o)) if o else 0.0 for o in offsets])
    hr = np.array([[min(h), max(h)] if h else [0.0, np.inf] for h in heights])
    return TemplateSet(CLASSES, np.stack(feats), np.array(labels, dtype=np.int64), centre, hr)
