"""Obstacle detections in the world frame and their fixed-size observation encoding.

:class:`Perception` holds the static geometry of one layout, the camera and the templates, and
turns a frame into :class:`Detection` records: segmentation (eqs 3-7), classification (eq 8),
ground-plane distance (eq 2) and bearing, placed in the world frame with the robot's known pose.
:func:`encode_detections` packs them into a ``(K, 6)`` float32 array for observations.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.layouts.loaders import Layout
from acodwa_env.perception.config import CameraConfig, LightingConfig, PipelineConfig, make_config
from acodwa_env.perception.scene import CLASSES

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

    Raises:
        ConfigError: on an invalid camera or pipeline configuration or an empty template set.
    """

    def __init__(
        self,
        layout: Layout,
        camera: CameraConfig | Mapping[str, Any] | None = None,
        pipeline: PipelineConfig | Mapping[str, Any] | None = None,
        templates: object | None = None,
        *,
        shelf_height: float = 2.0,
    ) -> None:
        from acodwa_env.perception.render import Renderer
        from acodwa_env.perception.templates import TemplateSet, build_templates

        self.camera_config = make_config(CameraConfig, camera)
        self.pipeline_config = make_config(PipelineConfig, pipeline)
        if templates is None:
            templates = build_templates(self.camera_config, pipeline_config=self.pipeline_config)
        if not isinstance(templates, TemplateSet):
            raise ConfigError(
                f"templates must be a TemplateSet (build_templates(...)), got "
                f"{type(templates).__name__}"
            )
        self.templates = templates
        self.renderer = Renderer(layout, self.camera_config, shelf_height=shelf_height)
        self.camera = self.renderer.camera

    def render(
        self,
        robot_pose: ArrayLike,
        objects: ArrayLike | Sequence[Sequence[object]] | None,
        rng: np.random.Generator | None = None,
        lighting: LightingConfig | Mapping[str, Any] | None = None,
    ) -> Any:
        """The simulated camera frame (:class:`~acodwa_env.perception.render.RenderedFrame`)."""
        light = make_config(LightingConfig, lighting)
        return self.renderer.render(robot_pose, objects, lighting=light, rng=rng)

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

    def detect_stages(self, frame: NDArray[np.uint8], robot_pose: ArrayLike) -> tuple[list, Any]:
        """Like :meth:`detect`, also returning the :class:`Segmentation` intermediates."""
        from acodwa_env.perception.pipeline import check_frame, segment
        from acodwa_env.perception.templates import contact_points, edge_feature

        frame = check_frame(frame, self.camera_config.shape)
        expected = self.renderer.expected_view(robot_pose)
        floor = self.renderer.expected_floor(robot_pose)
        cfg = self.pipeline_config
        seg = segment(frame, expected, cfg, floor)
        pose = np.asarray(robot_pose, dtype=np.float64).reshape(3)
        out: list[Detection] = []
        for blob in seg.blobs:
            feat = edge_feature(seg.denoised, blob, self.camera, cfg.clahe_clip)
            pts = contact_points(blob, self.camera)
            if feat is None or pts.size == 0:
                continue
            ci, zeta = self.templates.classify(feat, cfg.zeta0)
            if ci < 0 and not cfg.keep_unmatched:
                continue
            near = pts.mean(axis=0)
            rng_near = float(np.hypot(*near))
            offset = float(self.templates.centre_offset[ci]) if ci >= 0 else 0.0
            centre = near * (rng_near + offset) / max(rng_near, 1e-9)
            dist = float(np.hypot(*centre))
            if dist > self.camera_config.max_range:
                continue
            wx, wy = self.camera.to_world(pose, centre)[0]
            name = self.templates.classes[ci] if ci >= 0 else "unknown"
            bearing = math.atan2(centre[1], centre[0])
            bbox = (blob.x, blob.y, blob.w, blob.h)
            out.append(
                Detection(float(wx), float(wy), name, zeta, dist, bearing, bbox, blob.truncated)
            )
        out.sort(key=lambda d: d.distance)
        return out, seg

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
        out[i, 1] = (d.bearing + math.pi) % (2 * math.pi) - math.pi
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
