"""Top-down rendering of the warehouse with Pillow, plus planner overlays and video export.

Pixels appear only here: :class:`Renderer` owns the world-to-pixel transform (y flipped so that
world +y points up in the image).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from PIL import Image, ImageDraw

from acodwa_env.grid import OccupancyGrid

Color = tuple[int, int, int]
FLOOR: Color = (236, 236, 230)
SHELF: Color = (120, 92, 60)
STATION: Color = (190, 220, 190)
ROBOT_COLORS: tuple[Color, ...] = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (0, 128, 128), (188, 189, 34), (23, 190, 207),
)  # fmt: skip
WORKER: Color = (230, 180, 0)
CART: Color = (55, 55, 70)


@dataclass
class Overlay:
    """What a planner asks to draw for one robot.

    Attributes:
        polylines: (points (n, 2) in metres, colour) pairs.
        markers: (x, y, radius m, colour) circles.
    """

    polylines: list[tuple[NDArray[np.float64], Color]] = field(default_factory=list)
    markers: list[tuple[float, float, float, Color]] = field(default_factory=list)


class Renderer:
    """Draws frames of a layout at a fixed size.

    Args:
        grid: the floor plan.
        stations: station cells (n, 2).
        size: longest image edge in pixels.
    """

    def __init__(self, grid: OccupancyGrid, stations: NDArray[np.int64], size: int) -> None:
        x0, y0, x1, y1 = grid.extent
        self.x0, self.y1 = x0, y1
        self.scale = size / max(x1 - x0, y1 - y0)
        self.w = max(1, round((x1 - x0) * self.scale))
        self.h = max(1, round((y1 - y0) * self.scale))
        base = Image.new("RGB", (self.w, self.h), FLOOR)
        d = ImageDraw.Draw(base)
        r = grid.resolution
        for sx, sy in stations:
            self._rect(d, grid.origin[0] + sx * r, grid.origin[1] + sy * r, r, r, STATION)
        iy, ix = np.nonzero(grid.occupied)
        for cx, cy in zip(ix, iy, strict=True):
            self._rect(d, grid.origin[0] + cx * r, grid.origin[1] + cy * r, r, r, SHELF)
        self.background = base

    def px(self, x: float, y: float) -> tuple[float, float]:
        """World point to pixel coordinates."""
        return (x - self.x0) * self.scale, (self.y1 - y) * self.scale

    def _rect(
        self, d: ImageDraw.ImageDraw, x: float, y: float, w: float, h: float, c: Color
    ) -> None:
        a = self.px(x, y + h)
        b = self.px(x + w, y)
        d.rectangle([a, (b[0] - 1, b[1] - 1)], fill=c)

    def _box(
        self, d: ImageDraw.ImageDraw, pose: Sequence[float], hl: float, hw: float, c: Color
    ) -> None:
        x, y, th = pose
        cs, sn = math.cos(th), math.sin(th)
        pts = [
            self.px(x + lx * cs - ly * sn, y + lx * sn + ly * cs)
            for lx, ly in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw))
        ]
        d.polygon(pts, fill=c, outline=(20, 20, 20))
        tip = self.px(x + hl * cs, y + hl * sn)
        d.line([self.px(x, y), tip], fill=(255, 255, 255), width=max(1, round(self.scale * 0.08)))

    def frame(
        self,
        poses: NDArray[np.float64],
        present: NDArray[np.bool_],
        goals: NDArray[np.float64],
        half_size: tuple[float, float],
        obstacles: NDArray[np.float64],
        overlays: dict[int, Overlay],
        rays: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> NDArray[np.uint8]:
        """Draws one frame.

        Args:
            poses: (n, 3) robot poses.
            present: (n,) robots still in the world.
            goals: (n, 2) goals.
            half_size: robot (half_length, half_width).
            obstacles: (m, 7) obstacle rows (x, y, theta, hl, hw, kind, owner).
            overlays: robot index -> overlay.
            rays: optional (origins (k, 2), endpoints (k, 2)) of lidar rays.

        Returns:
            An (h, w, 3) uint8 image.
        """
        img = self.background.copy()
        d = ImageDraw.Draw(img)
        lw = max(1, round(self.scale * 0.06))
        if rays is not None:
            for o, e in zip(rays[0], rays[1], strict=True):
                d.line([self.px(*o), self.px(*e)], fill=(255, 150, 150), width=1)
        for idx, ov in overlays.items():
            for pts, col in ov.polylines:
                if len(pts) >= 2:
                    d.line([self.px(float(p[0]), float(p[1])) for p in pts], fill=col, width=lw)
            for x, y, rad, col in ov.markers:
                cx, cy = self.px(x, y)
                rr = max(1.0, rad * self.scale)
                d.ellipse([cx - rr, cy - rr, cx + rr, cy + rr], outline=col, width=lw)
            del idx
        for i, g in enumerate(goals):
            if not present[i]:
                continue
            col = ROBOT_COLORS[i % len(ROBOT_COLORS)]
            cx, cy = self.px(g[0], g[1])
            rr = 0.25 * self.scale
            d.line([cx - rr, cy - rr, cx + rr, cy + rr], fill=col, width=lw * 2)
            d.line([cx - rr, cy + rr, cx + rr, cy - rr], fill=col, width=lw * 2)
        for o in obstacles:
            if o[5] == 1.0:
                cx, cy = self.px(o[0], o[1])
                rr = o[3] * self.scale
                d.ellipse([cx - rr, cy - rr, cx + rr, cy + rr], fill=WORKER, outline=(40, 40, 0))
            else:
                self._box(d, o[:3], o[3], o[4], CART)
        for i, p in enumerate(poses):
            if present[i]:
                self._box(d, p, half_size[0], half_size[1], ROBOT_COLORS[i % len(ROBOT_COLORS)])
        return np.asarray(img, dtype=np.uint8)


def save_video(frames: Sequence[NDArray[np.uint8]], path: str | Path, fps: int = 10) -> Path:
    """Writes frames to an MP4 (``.mp4``) or an animated GIF (``.gif``).

    Args:
        frames: RGB uint8 frames of equal size.
        path: output file; the suffix picks the format.
        fps: frames per second.

    Returns:
        The written path.
    """
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        imageio.mimsave(path, list(frames), duration=1.0 / fps, loop=0)
    else:
        even: list[Any] = [f[: f.shape[0] // 2 * 2, : f.shape[1] // 2 * 2] for f in frames]
        imageio.mimsave(path, even, fps=fps, macro_block_size=1)
    return path
