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
    """

    classes: tuple[str, ...]
    features: NDArray[np.float32]
    labels: NDArray[np.int64]
    centre_offset: NDArray[np.float64]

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

    def classify(self, feature: NDArray[np.float32], zeta0: float) -> tuple[int, float]:
        """Class index (-1 if every ``zeta(i) <= zeta0``) and its similarity."""
        sims = self.similarities(feature)
        best = int(np.argmax(sims))
        return (best if sims[best] > zeta0 else -1), float(sims[best])


def contact_points(blob: Blob, camera: PinholeCamera) -> NDArray[np.float64]:
    """Robot-frame floor points (eq 2 + bearing) under the lowest pixel of each blob column.

    Only columns at least half as tall as the blob's tallest column count: a cast shadow that
    survived shade removal is a thin strip on the floor and would pull the contact nearer.
    """
    height = blob.mask.sum(axis=0)
    cols = np.flatnonzero((blob.bottom >= 0) & (height >= 0.5 * height.max()))
    u = blob.x + cols.astype(np.float64)
    v = blob.bottom[cols].astype(np.float64) + 0.5  # the contact is the pixel's lower edge
    pts = camera.ground_point(u, v)
    return pts[np.isfinite(pts).all(axis=1)]


def edge_feature(
    image: NDArray[np.uint8], blob: Blob, camera: PinholeCamera, clahe_clip: float = 2.0
) -> NDArray[np.float32] | None:
    """The edge feature ``tau_T`` of a blob (see the module docstring), or None.

    Args:
        image: denoised uint8 frame.
        blob: the blob.
        camera: the camera (for the metric window).
        clahe_clip: CLAHE clip limit of the eqs (4)-(5) enhancement.

    Returns:
        A unit-norm float32 vector, or None if the blob has no ground contact below the horizon.
    """
    import cv2

    cols = np.flatnonzero(blob.bottom >= 0)
    if cols.size == 0:
        return None
    v_b = float(np.max(blob.bottom[cols])) + 0.5
    d = float(camera.ground_distance(v_b))
    if not math.isfinite(d) or d <= 0:
        return None
    scale = camera.f * math.cos(camera.alpha) / d  # pixels per metre at the contact depth
    w_px, h_px = WINDOW_M[0] * scale, WINDOW_M[1] * scale
    cu = blob.x + 0.5 * (cols[0] + cols[-1])
    cv_ = v_b + 0.05 * scale - 0.5 * h_px
    size = (max(round(w_px), 4), max(round(h_px), 4))
    full = np.zeros(image.shape, np.uint8)
    full[blob.y : blob.y + blob.h, blob.x : blob.x + blob.w] = blob.mask
    crop = cv2.getRectSubPix(image, size, (float(cu), float(cv_)))
    mcrop = cv2.getRectSubPix(full * 255, size, (float(cu), float(cv_)))
    crop = cv2.resize(crop, PATCH, interpolation=cv2.INTER_AREA)
    m = cv2.resize(mcrop, PATCH, interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    eq = equalize(crop, clahe_clip).astype(np.float32)
    inside = m > 0.5
    fill = float(eq[inside].mean()) if inside.any() else 128.0
    img = np.where(inside, eq, fill)
    return np.concatenate([_hog(img), _hog(255.0 * m)]).astype(np.float32)


def _hog(img: NDArray[np.float32]) -> NDArray[np.float32]:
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
) -> TemplateSet:
    """Renders every class on an open floor and collects templates ``tau_B(i)`` (eq 8).

    Args:
        camera_config: the robot camera (:class:`CameraConfig` or mapping); None: defaults.
        pipeline_config: pipeline parameters (:class:`PipelineConfig` or mapping).
        ranges: object distances from the robot, m.
        n_headings: object headings per range (evenly spaced over a half turn).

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
    from acodwa_env.perception.pipeline import segment
    from acodwa_env.perception.render import Renderer
    from acodwa_env.perception.scene import CLASSES, make_object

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
    for ci, name in enumerate(CLASSES):
        for r in ranges:
            for k in range(n_headings):
                th = math.pi * k / n_headings
                obj = make_object(name, pose[0] + r, pose[1], th)
                fr = renderer.render(pose, [obj], lighting=light)
                seg = segment(fr.image, fr.expected, pcfg)
                if not seg.blobs:
                    continue
                blob = max(seg.blobs, key=lambda b: b.area)
                f = edge_feature(seg.denoised, blob, camera, pcfg.clahe_clip)
                pts = contact_points(blob, camera)
                if f is None or pts.size == 0:
                    continue
                feats.append(f / max(float(np.linalg.norm(f)), 1e-9))
                labels.append(ci)
                offsets[ci].append(r - float(np.hypot(*pts.mean(axis=0))))
    if not feats:
        raise ConfigError("no template could be rendered; check the camera configuration")
    centre = np.array([float(np.median(o)) if o else 0.0 for o in offsets])
    return TemplateSet(CLASSES, np.stack(feats), np.array(labels, dtype=np.int64), centre)
