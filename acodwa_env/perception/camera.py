"""Pinhole camera geometry: projection (eq 1), ground-plane distance (eq 2) and bearing.

Frames: the *robot frame* has X forward, Y left, Z up, origin on the floor below the robot
centre. The camera sits at ``(mount_forward, 0, H)`` and its optical axis is pitched down by the
tilt ``alpha``. Camera coordinates are OpenCV's (x right, y down, z along the optical axis);
pixel ``(u, v)`` is column ``u``, row ``v``, principal point at the image centre.

Eq (2) of the paper, ``d = H (k1 f - h tan(alpha)) / (k1 f tan(alpha) + h)``, is exactly the
forward ground distance of the floor point seen at image ordinate ``h = v - c_y`` (pixels below
the principal point) by a camera of height ``H``, tilt ``alpha`` and focal length ``k1 f`` in
pixels: the ray's depression is ``alpha + atan(h / (k1 f))`` and
``d = H / tan(alpha + atan(h / k1 f))``; expanding the tangent of the sum gives eq (2).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from acodwa_env.perception.config import CameraConfig


class PinholeCamera:
    """Geometry of a :class:`CameraConfig`: rays, projection, eq (2).

    Args:
        config: the camera configuration.
    """

    def __init__(self, config: CameraConfig) -> None:
        self.config = config
        self.f = config.focal
        self.cx = 0.5 * config.width - 0.5
        self.cy = 0.5 * config.height - 0.5
        self.H = config.mount_height
        self.alpha = config.tilt
        ca, sa = math.cos(self.alpha), math.sin(self.alpha)
        # Columns: camera x, y, z axes expressed in the (level) robot frame.
        self.R = np.array([[0.0, -sa, ca], [-1.0, 0.0, 0.0], [0.0, -ca, -sa]])
        #: Homographies between this image and the *level* view with the same intrinsics (the
        #: camera rotated up by the tilt): there every world vertical is an image column.
        self.level_to_image = self.level_homography(self.f, self.cx, self.cy)
        self.image_to_level = np.linalg.inv(self.level_to_image)

    @property
    def K(self) -> NDArray[np.float64]:
        """The 3x3 intrinsic matrix."""
        return np.array([[self.f, 0.0, self.cx], [0.0, self.f, self.cy], [0.0, 0.0, 1.0]])

    def project(self, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Projects robot-frame points to pixels (eq 1: image position scales as ``k_c/depth``).

        Args:
            points: (n, 3) points (X forward, Y left, Z up) in the robot frame, m.

        Returns:
            (n, 2) pixel coordinates (u, v) and an (n,) mask of points in front of the camera.
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        rel = p - np.array([self.config.mount_forward, 0.0, self.H])
        cam = rel @ self.R  # rows: (x, y, z) in camera coordinates
        z = cam[:, 2]
        front = z > 1e-6
        zs = np.where(front, z, 1.0)
        uv = np.stack([self.cx + self.f * cam[:, 0] / zs, self.cy + self.f * cam[:, 1] / zs], 1)
        return uv, front

    def ground_distance(self, v: ArrayLike) -> NDArray[np.float64]:
        """Forward distance from the camera to the floor point imaged at row ``v`` (eq 2).

        Args:
            v: image row(s), pixels (fractional rows allowed).

        Returns:
            ``d = H (k1 f - h tan a) / (k1 f tan a + h)``, m, with ``h = v - c_y``; ``inf`` for
            rows at or above the horizon.
        """
        h = np.asarray(v, dtype=np.float64) - self.cy
        ta = math.tan(self.alpha)
        den = self.f * ta + h
        with np.errstate(divide="ignore", invalid="ignore"):
            d = self.H * (self.f - h * ta) / den
        return np.where(den > 1e-9, d, np.inf)

    def ground_point(self, u: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
        """Robot-frame floor point (X, Y) seen at pixel (u, v): eq (2) plus the bearing.

        Args:
            u: column(s), pixels.
            v: row(s), pixels, below the horizon.

        Returns:
            (..., 2) array of (X forward, Y left) in the robot frame, m (``inf`` above the
            horizon).
        """
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        d = self.ground_distance(v)  # eq (2): forward distance from the camera
        a = (u - self.cx) / self.f
        b = (v - self.cy) / self.f
        ca, sa = math.cos(self.alpha), math.sin(self.alpha)
        # Lateral offset: the ray (a, b, 1) reaches the floor after H / (b cos a + sin a).
        with np.errstate(divide="ignore", invalid="ignore"):
            lateral = -a * d / (ca - b * sa)
        return np.stack([d + self.config.mount_forward, lateral], axis=-1)

    def bearing(self, u: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
        """Bearing (rad, counter-clockwise from the heading) of the ray through (u, v).

        With a tilted camera the azimuth of a pixel depends on its row as well as its column:
        ``atan2(-a, cos(alpha) - b sin(alpha))`` with ``a, b`` the normalised coordinates.
        """
        a = (np.asarray(u, dtype=np.float64) - self.cx) / self.f
        b = (np.asarray(v, dtype=np.float64) - self.cy) / self.f
        return np.arctan2(-a, math.cos(self.alpha) - b * math.sin(self.alpha))

    def horizon_row(self) -> float:
        """Image row of the horizon (rays parallel to the floor)."""
        return self.cy - self.f * math.tan(self.alpha)

    def nearest_visible_floor(self) -> float:
        """Forward distance (from the robot centre) of the floor seen by the bottom row, m."""
        return float(self.ground_distance(self.config.height - 0.5)) + self.config.mount_forward

    def level_homography(self, f_v: float, cx_v: float, cy_v: float) -> NDArray[np.float64]:
        """Homography from a level (untilted) virtual image to this tilted image.

        The renderer draws an untilted view (vertical lines stay columns) with intrinsics
        ``(f_v, cx_v, cy_v)`` and warps it with this homography (a pure rotation about the
        optical centre, ``K R_tilt K_v^-1``).
        """
        ca, sa = math.cos(self.alpha), math.sin(self.alpha)
        # Camera axes of the level camera in terms of the tilted one: rotation about x.
        rot = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
        kv = np.array([[f_v, 0.0, cx_v], [0.0, f_v, cy_v], [0.0, 0.0, 1.0]])
        return self.K @ rot @ np.linalg.inv(kv)

    def to_level(
        self, u: ArrayLike, v: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Image pixels (u, v) to the level view (same focal length and principal point)."""
        return _apply_h(np.asarray(self.image_to_level, dtype=np.float64), u, v)

    def from_level(
        self, ul: ArrayLike, vl: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Level-view pixels back to this (tilted) image."""
        return _apply_h(self.level_to_image, ul, vl)

    def to_world(self, pose: ArrayLike, local: ArrayLike) -> NDArray[np.float64]:
        """Robot-frame (X, Y) points to world (x, y) given the robot ``pose`` (x, y, theta)."""
        x, y, th = (float(c) for c in np.asarray(pose, dtype=np.float64).reshape(3))
        p = np.asarray(local, dtype=np.float64).reshape(-1, 2)
        c, s = math.cos(th), math.sin(th)
        return np.stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1]], axis=1)


def _apply_h(
    hom: NDArray[np.float64], u: ArrayLike, v: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = hom[2, 0] * u + hom[2, 1] * v + hom[2, 2]
    return (hom[0, 0] * u + hom[0, 1] * v + hom[0, 2]) / w, (
        hom[1, 0] * u + hom[1, 1] * v + hom[1, 2]
    ) / w
