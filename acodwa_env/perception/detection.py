"""Obstacle detections in the world frame and their fixed-size observation encoding.

:class:`Perception` holds the static geometry of one layout, the camera and the templates, and
turns a frame into :class:`Detection` records: segmentation (eqs 3-7), classification (eq 8),
ground-plane distance (eq 2) and bearing, placed in the world frame with the robot's known pose.
:func:`encode_detections` packs them into a ``(K, 6)`` float32 array for observations.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.geometry import wrap_angle
from acodwa_env.layouts.layout import Layout
from acodwa_env.perception.config import CameraConfig, LightingConfig, PipelineConfig, make_config
from acodwa_env.perception.scene import CLASS_SIZES, CLASSES

#: Implementations of the pipeline stages (see :class:`Perception`).
METHODS: tuple[str, ...] = ("kernel", "reference")
#: Upper bound of an interpretation's score (eq 8's cosine, plus float rounding).
_SCORE_MAX = 1.0 + 1e-6

#: Columns of one observation slot (see :func:`encode_detections`).
OBS_COLUMNS: tuple[str, ...] = ("range", "bearing", *(f"is_{c}" for c in CLASSES), "valid")


@dataclass(frozen=True)
class Detection:
    """One detected obstacle.

    Attributes:
        x, y: estimated centre in the world frame, m.
        class_name: one of :data:`acodwa_env.perception.scene.CLASSES`, or "unknown".
        confidence: best cosine similarity ``zeta`` of eq (8), in [-1, 1].
        distance: range from the robot centre to the estimated centre, m.
        bearing: direction of the centre, rad, counter-clockwise from the robot heading.
        bbox: image bounding box (u, v, w, h), pixels.
        truncated: the blob touches the image border (its ground contact may be hidden).
    """

    x: float
    y: float
    class_name: str
    confidence: float
    distance: float
    bearing: float
    bbox: tuple[int, int, int, int] = (0, 0, 0, 0)
    truncated: bool = False


class Perception:
    """Camera perception of one layout: render (simulation side) and detect (robot side).

    Args:
        layout: the floor plan (the robot knows it: it renders the expected view from it).
        camera: :class:`CameraConfig` or mapping (None: defaults).
        pipeline: :class:`PipelineConfig` or mapping (None: defaults).
        templates: a :class:`TemplateSet`; None builds one for this camera (about a second).
        shelf_height: shelf height, m.
        method: ``"kernel"`` (default: the compiled stages of
            :mod:`acodwa_env.perception.kernels`) or ``"reference"`` (the previous numpy
            implementation of every stage that has a kernel, kept for comparison and the
            benchmark's ratios). Both give the same detections up to float rounding.

    Raises:
        ConfigError: on an invalid camera or pipeline configuration, an empty template set or
            an unknown ``method``.
    """

    def __init__(
        self,
        layout: Layout,
        camera: CameraConfig | Mapping[str, Any] | None = None,
        pipeline: PipelineConfig | Mapping[str, Any] | None = None,
        templates: object | None = None,
        *,
        shelf_height: float = 2.0,
        method: str = "kernel",
    ) -> None:
        from acodwa_env.perception.render import Renderer
        from acodwa_env.perception.templates import TemplateSet, build_templates

        if method not in METHODS:
            raise ConfigError(f"method must be one of {METHODS}, got {method!r}")
        #: ``"kernel"`` or ``"reference"`` (see the class docstring); may be changed later.
        self.method = method
        #: OpenCV threads while :meth:`detect` runs (the setting is restored afterwards);
        #: None leaves OpenCV's setting alone. On 320 x 240 frames and 24 x 32 crops OpenCV's
        #: thread pool costs CPU time without saving wall time (CLAHE: twice the CPU time).
        self.cv2_threads: int | None = 1
        self.camera_config = make_config(CameraConfig, camera)
        self.pipeline_config = make_config(PipelineConfig, pipeline)
        if templates is None:
            templates = build_templates(
                self.camera_config, pipeline_config=self.pipeline_config, method=method
            )
        if not isinstance(templates, TemplateSet):
            raise ConfigError(
                f"templates must be a TemplateSet (build_templates(...)), got "
                f"{type(templates).__name__}"
            )
        self.templates = templates
        self.renderer = Renderer(layout, self.camera_config, shelf_height=shelf_height)
        self.camera = self.renderer.camera
        #: Poses whose expected views are kept (see :meth:`expected`).
        self.expected_cache_size = 8
        self._expected_cache: dict[tuple[float, float, float], Any] = {}
        # centre minus near-surface range of the top of each class (worker: head radius)
        self._top_offset = np.array([0.5 * min(CLASS_SIZES[c][:2]) * 0.45 for c in CLASSES])

    def render(
        self,
        robot_pose: ArrayLike,
        objects: ArrayLike | Sequence[Sequence[object]] | None,
        rng: np.random.Generator | None = None,
        lighting: LightingConfig | Mapping[str, Any] | None = None,
    ) -> Any:
        """The simulated camera frame (:class:`~acodwa_env.perception.render.RenderedFrame`)."""
        light = make_config(LightingConfig, lighting)
        return self.renderer.render(robot_pose, cast(Any, objects), lighting=light, rng=rng)

    def detect(self, frame: NDArray[np.uint8], robot_pose: ArrayLike) -> list[Detection]:
        """Runs the whole pipeline on a camera frame taken at ``robot_pose``.

        Args:
            frame: (height, width) uint8 grey frame.
            robot_pose: the robot's own pose (x, y, theta), world frame (localisation).

        Returns:
            Detections within ``max_range``, nearest first.

        Raises:
            FrameError: if the frame has the wrong shape or dtype.
        """
        return self.detect_stages(frame, robot_pose)[0]

    def expected(self, robot_pose: ArrayLike) -> tuple[NDArray[np.uint8], NDArray[np.bool_], Any]:
        """The expected view of ``robot_pose``, its floor mask and its denoised copy.

        All three depend on the pose only (the map is static), so they are computed once per
        pose and kept for the last :attr:`expected_cache_size` poses (exact poses, no
        bucketing: a pose a centimetre away renders its own view).
        """
        from acodwa_env.perception.pipeline import denoise
        from acodwa_env.perception.render import _pose_key

        key = _pose_key(robot_pose)
        hit = self._expected_cache.get(key)
        if hit is None:
            cfg = self.pipeline_config
            exp, floor = self.renderer.expected(key, self.method)
            hit = (exp, floor, denoise(exp, cfg.median_ksize, cfg.mean_ksize))
            if len(self._expected_cache) >= self.expected_cache_size:
                self._expected_cache.pop(next(iter(self._expected_cache)))
            self._expected_cache[key] = hit
        return hit

    def clear_cache(self) -> None:
        """Forgets the cached expected views (the next frame of a pose renders it again)."""
        self._expected_cache.clear()
        self.renderer._cache_key = None

    def detect_stages(
        self, frame: NDArray[np.uint8], robot_pose: ArrayLike,
        timings: dict[str, float] | None = None,
    ) -> tuple[list, Any]:  # fmt: skip
        """Like :meth:`detect`, also returning the :class:`Segmentation` intermediates.

        Args:
            frame: (height, width) uint8 grey frame.
            robot_pose: the robot's own pose (x, y, theta), world frame.
            timings: if given, receives the CPU time (``time.process_time``, s) of each stage:
                ``"expected"`` (the expected view, its floor mask and denoised copy; about 0
                when cached), ``"segment"`` (eqs 3-7, shade removal, morphology, contours) and
                ``"interpret"`` (eq 8 matching, splitting merged blobs, eq 2 positions).
        """
        with _cv2_threads(self.cv2_threads if self.method == "kernel" else None):
            return self._detect_stages(frame, robot_pose, timings)

    def _detect_stages(
        self, frame: NDArray[np.uint8], robot_pose: ArrayLike, timings: dict[str, float] | None
    ) -> tuple[list, Any]:
        from acodwa_env.perception.pipeline import check_frame, segment, segment_reference

        t0 = time.process_time()
        frame = check_frame(frame, self.camera_config.shape)
        expected, floor, bg = self.expected(robot_pose)
        t1 = time.process_time()
        cfg = self.pipeline_config
        seg = (segment_reference if self.method == "reference" else segment)(
            frame, expected, cfg, floor, bg
        )
        t2 = time.process_time()
        pose = np.asarray(robot_pose, dtype=np.float64).reshape(3)
        out: list[Detection] = []
        for blob in seg.blobs:
            hyps = self._explain(seg.denoised, blob, cfg.split_depth, False)[0]
            if not hyps and cfg.keep_unmatched:
                hyps = self._hypothesis(seg.denoised, blob, False, unmatched=True)
            for hyp in hyps:
                det = self._detection(pose, hyp)
                if det is not None:
                    out.append(det)
        out = _suppress(out, cfg.nms_radius)
        if timings is not None:
            timings["expected"] = t1 - t0
            timings["segment"] = t2 - t1
            timings["interpret"] = time.process_time() - t2
        return out, seg

    # ------------------------------------------------------------------ blob interpretation
    def _profile(self, blob: Any) -> Any:
        """The blob's :class:`~acodwa_env.perception.templates.LevelProfile` (or None)."""
        from acodwa_env.perception import templates as tp

        if self.method == "reference":
            return tp.level_profile_reference(blob, self.camera)
        return tp.level_profile(blob, self.camera)

    def _hypothesis(
        self, image: NDArray[np.uint8], blob: Any, occluded: bool, unmatched: bool = False,
        prof: Any = None,
    ) -> list[_Hyp]:  # fmt: skip
        """``[hypothesis]`` if eq (8) accepts the blob (or ``unmatched``), else [].

        ``prof``: the blob's level profile if already computed.
        """
        from acodwa_env.perception import templates as tp

        if self.method == "reference":
            edge_feature, contact_points = tp.edge_feature_reference, tp.contact_points_reference
        else:
            edge_feature, contact_points = tp.edge_feature, tp.contact_points
        apparent_height = tp.apparent_height

        if prof is None:
            prof = self._profile(blob)
        if prof is None:
            return []
        feat = edge_feature(image, blob, self.camera, self.pipeline_config.clahe_clip, prof)
        pts = contact_points(blob, self.camera, prof)
        if feat is None or pts.size == 0:
            return []
        # a part whose base is hidden behind the part below it has no size cue at its base
        height = None if occluded else apparent_height(prof, self.camera)
        ci, zeta = self.templates.classify(feat, self.pipeline_config.zeta0, height)
        if ci < 0 and not unmatched:
            return []
        return [_Hyp(blob, ci, zeta, pts, prof, occluded)]

    def _explain(
        self, image: NDArray[np.uint8], blob: Any, depth: int, occluded: bool, top: bool = True
    ) -> tuple[list[_Hyp], float]:
        """The best interpretation of a blob: itself, or recursively split into obstacles.

        Obstacles that touch in the image (one behind and above another, side by side, or
        joined by a shadow) form one blob, which matches no template or only one of them.
        Cut candidates are level-view columns where the blob's ground contact or top jumps
        and image rows where its width (in level-view columns) jumps; the interpretation
        score is the area-weighted ``zeta`` of the accepted parts (0 for a part eq (8)
        rejects) minus ``split_penalty`` per extra part.

        Returns:
            The hypotheses and the score.
        """
        prof = self._profile(blob)
        whole = self._hypothesis(image, blob, occluded, prof=prof)
        best, score = whole, (whole[0].zeta if whole else 0.0)
        if depth <= 0 or blob.area < 2 * self.pipeline_config.min_area:
            return best, score
        # the top level splits weak matches too (a merged blob often resembles one of its
        # obstacles), the parts only when they barely pass eq (8) (zeta < zeta_0 + 0.1)
        limit = self.pipeline_config.split_above if top else self.pipeline_config.zeta0 + 0.1
        if whole and whole[0].zeta >= limit:
            return best, score
        pen = self.pipeline_config.split_penalty
        reference = self.method == "reference"
        # (the reference recomputes the profile in _cuts, as the previous implementation did)
        for a, b, stacked in self._cuts(blob, None if reference else prof):
            ha, sa = self._explain(image, a, depth - 1, occluded or stacked, False)
            if not ha:
                continue
            # no interpretation of b scores above 1 (zeta is a cosine, splits cost), so
            # skip b when even that would not beat the best so far (exact pruning)
            bound = (a.area * sa + b.area * _SCORE_MAX) / blob.area - pen * len(ha)
            if not reference and bound <= score:
                continue
            hb, sb = self._explain(image, b, depth - 1, occluded, False)
            if not hb:
                continue
            s = (a.area * sa + b.area * sb) / blob.area - pen * (len(ha) + len(hb) - 1)
            if s > score:
                best, score = ha + hb, s
        return best, score

    def _cuts(self, blob: Any, prof: Any = None) -> list[tuple[Any, Any, bool]]:
        """``(part a, part b, stacked)`` from the strongest cut candidates.

        ``stacked``: a horizontal cut; ``a`` is then the upper part, whose base is hidden.
        ``prof``: the blob's level profile if already computed.
        """
        from acodwa_env.perception import kernels
        from acodwa_env.perception.pipeline import make_blob

        cfg = self.pipeline_config
        reference = self.method == "reference"
        if prof is None:
            prof = self._profile(blob)
        if prof is None or prof.count.size < 3:
            return []
        hmax = float(prof.height.max())
        if hmax < 6:
            return []
        ys, xs = np.nonzero(blob.mask)
        sides: list[tuple[NDArray[np.bool_], bool]] = []
        # vertical cuts: the bottom or the top jumps between neighbouring level columns
        bot, top = prof.bottom, prof.top
        n = bot.size
        if n >= 6:
            c = np.arange(2, n - 2)
            jump = np.maximum(
                np.abs(bot[c + 1] - bot[c - 2]) / hmax, np.abs(top[c + 1] - top[c - 2]) / hmax
            )
            jump = np.minimum(jump, 2.0)
            for k in _peaks(jump, 0.15, cfg.split_max_cuts):
                sides.append((prof.ul < prof.col0 + c[k] + 0.5, False))
        # horizontal cuts: the width of the rows jumps (stacked obstacles); the tilt keeps
        # image rows horizontal, so rows are cut in the image, widths measured in level columns
        if blob.h >= 8:
            if reference:
                lo = np.full(blob.h, np.inf)
                hi = np.full(blob.h, -np.inf)
                np.minimum.at(lo, ys, prof.ul)
                np.maximum.at(hi, ys, prof.ul)
            else:
                lo, hi = kernels.row_extent(ys, prof.ul, blob.h)
            width = hi - lo + 1.0
            r = np.arange(3, blob.h - 3)
            wa, wb = width[r - 3], width[r + 3]
            ratio = np.maximum(wa, wb) / np.maximum(np.minimum(wa, wb), 1.0)
            score = np.log(np.maximum(ratio, 1.0))
            for k in _peaks(score, 0.4, cfg.split_max_cuts):
                sides.append((ys < r[k], True))
        out = []
        shape = self.camera_config.shape
        for side, stacked in sides:
            parts = []
            for keep in (True, False):
                if reference:
                    sel = side if keep else ~side
                    m = np.zeros(blob.mask.shape, np.uint8)
                    m[ys[sel], xs[sel]] = 1
                    m = _largest_component(m)
                    if int(m.sum()) < cfg.min_area:
                        break
                    parts.append(make_blob(m.astype(bool), blob.x, blob.y, shape))
                    continue
                part, x0, y0, area = kernels.largest_part(blob.mask, side, keep)
                if area < cfg.min_area:
                    break
                parts.append(make_blob(part, blob.x + int(x0), blob.y + int(y0), shape))
            if len(parts) == 2:
                out.append((parts[0], parts[1], stacked))
        return out

    def _detection(self, pose: NDArray[np.float64], hyp: _Hyp) -> Detection | None:
        ci = hyp.ci
        near = hyp.pts.mean(axis=0)
        rng_near = float(np.hypot(*near))
        offset = float(self.templates.centre_offset[ci]) if ci >= 0 else 0.0
        centre = near * (rng_near + offset) / max(rng_near, 1e-9)
        name = self.templates.classes[ci] if ci >= 0 else "unknown"
        tall = CLASS_SIZES[name][2] - self.camera.H if name in CLASS_SIZES else 0.0
        if hyp.occluded and tall > 0.5:
            # base hidden: range from the top of an obstacle of known height (level view:
            # the top at height z and forward distance X is imaged at c_y - f (z - H) / X)
            prof = hyp.prof
            v_top = float(np.min(prof.top))
            if v_top < self.camera.cy - 1.0:
                x_cam = self.camera.f * tall / (self.camera.cy - v_top)
                u_mid = prof.col0 + 0.5 * prof.count.size
                lateral = -(u_mid - self.camera.cx) / self.camera.f * x_cam
                fwd = x_cam + self.camera_config.mount_forward
                r_top = math.hypot(fwd, lateral)
                centre = np.array([fwd, lateral]) * (r_top + self._top_offset[ci]) / r_top
        dist = float(np.hypot(*centre))
        if dist > self.camera_config.max_range:
            return None
        wx, wy = self.camera.to_world(pose, centre)[0]
        bearing = math.atan2(centre[1], centre[0])
        b = hyp.blob
        bbox = (b.x, b.y, b.w, b.h)
        return Detection(float(wx), float(wy), name, hyp.zeta, dist, bearing, bbox, b.truncated)

    def observe(
        self,
        robot_pose: ArrayLike,
        objects: ArrayLike | Sequence[Sequence[object]] | None,
        rng: np.random.Generator | None = None,
        lighting: LightingConfig | Mapping[str, Any] | None = None,
    ) -> list[Detection]:
        """Renders the frame of a robot at ``robot_pose`` and detects the obstacles in it.

        Args:
            robot_pose: (x, y, theta) of the observing robot, world frame.
            objects: dynamic objects, rows (x, y, theta, length, width, height, class); the
                observing robot itself must not be in the list.
            rng: generator for the sensor noise (None: noise free).
            lighting: lighting of this frame (None: nominal with shadows).

        Returns:
            Detections, nearest first.
        """
        frame = self.render(robot_pose, objects, rng, lighting)
        return self.detect(frame.image, robot_pose)


@contextmanager
def _cv2_threads(n: int | None) -> Iterator[None]:
    """Runs the block with ``cv2.setNumThreads(n)`` and restores the setting (None: as is)."""
    if n is None:
        yield
        return
    import cv2

    prev = cv2.getNumThreads()
    cv2.setNumThreads(n)
    try:
        yield
    finally:
        cv2.setNumThreads(prev)


@dataclass(frozen=True)
class _Hyp:
    """One accepted interpretation of a (part of a) blob."""

    blob: Any
    ci: int
    zeta: float
    pts: NDArray[np.float64]
    prof: Any
    occluded: bool


def _suppress(dets: list[Detection], radius: float) -> list[Detection]:
    """Non-maximum suppression: of detections closer than ``radius``, the best zeta stays.

    Two obstacles cannot stand closer than their footprints allow, so such pairs are one
    obstacle explained twice (e.g. by a split and by a part of it). Returns nearest first.
    """
    kept: list[Detection] = []
    for d in sorted(dets, key=lambda d: -d.confidence):
        if all(math.hypot(d.x - k.x, d.y - k.y) >= radius for k in kept):
            kept.append(d)
    return sorted(kept, key=lambda d: d.distance)


def _peaks(score: NDArray[np.float64], thr: float, k: int) -> list[int]:
    """Indices of up to ``k`` local maxima of ``score`` above ``thr``, strongest first."""
    if score.size == 0:
        return []
    left = np.concatenate([[-np.inf], score[:-1]])
    right = np.concatenate([score[1:], [-np.inf]])
    cand = np.flatnonzero((score > thr) & (score >= left) & (score >= right))
    out: list[int] = []
    for i in cand[np.argsort(-score[cand], kind="stable")]:
        if all(abs(int(i) - j) > 3 for j in out):  # one cut per plateau
            out.append(int(i))
        if len(out) == k:
            break
    return out


def _largest_component(m: NDArray[np.uint8]) -> NDArray[np.uint8]:
    import cv2

    n, lab, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n <= 2:
        return m
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return (lab == best).astype(np.uint8)


def observe(
    layout: Layout,
    camera_config: CameraConfig | Mapping[str, Any] | None,
    robot_pose: ArrayLike,
    objects: ArrayLike | Sequence[Sequence[object]] | None,
    rng: np.random.Generator | None = None,
    *,
    lighting: LightingConfig | Mapping[str, Any] | None = None,
) -> list[Detection]:
    """One-shot :meth:`Perception.observe`.

    Builds the templates on every call; keep a :class:`Perception` for repeated use.
    """
    return Perception(layout, camera_config).observe(robot_pose, objects, rng, lighting)


def encode_detections(
    detections: Sequence[Detection], n_slots: int = 8, max_range: float = 8.0
) -> NDArray[np.float32]:
    """Packs detections into a fixed ``(n_slots, 6)`` float32 array, nearest first.

    Columns (:data:`OBS_COLUMNS`): range (m, in [0, max_range]), bearing (rad, in [-pi, pi]),
    one-hot class (robot, worker, cart; all zero for "unknown"), valid (1 for a detection, 0
    for an empty slot, whose other entries are 0). Detections beyond ``max_range`` or beyond
    the first ``n_slots`` are dropped.

    Raises:
        ConfigError: if ``n_slots < 1`` or ``max_range <= 0``.
    """
    if n_slots < 1 or not max_range > 0:
        raise ConfigError(f"need n_slots >= 1 and max_range > 0, got {n_slots}, {max_range}")
    out = np.zeros((n_slots, len(OBS_COLUMNS)), dtype=np.float32)
    kept = sorted((d for d in detections if d.distance <= max_range), key=lambda d: d.distance)
    for i, d in enumerate(kept[:n_slots]):
        out[i, 0] = d.distance
        out[i, 1] = wrap_angle(d.bearing)
        if d.class_name in CLASSES:
            out[i, 2 + CLASSES.index(d.class_name)] = 1.0
        out[i, -1] = 1.0
    return out


def observation_bounds(
    n_slots: int = 8, max_range: float = 8.0
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """``(low, high)`` arrays of :func:`encode_detections` for a ``gymnasium.spaces.Box``."""
    low = np.zeros((n_slots, len(OBS_COLUMNS)), dtype=np.float32)
    high = np.ones((n_slots, len(OBS_COLUMNS)), dtype=np.float32)
    low[:, 1], high[:, 0], high[:, 1] = -math.pi, max_range, math.pi
    return low, high
