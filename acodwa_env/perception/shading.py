"""Surface appearance of the synthetic scene: material albedo textures and cast shadows.

Materials are grey (the pipeline works on grey frames); each class has its own pattern so that
edge features tell them apart: robots are dark with a bright band and a black bumper, workers
have dark trousers, a high-visibility vest with a reflective stripe and a head, carts show a
wire mesh of vertical bars between a bright top rail and dark wheels. Shadows are the floor
points whose path to the directional light meets an object (its footprint swept away from the
light), an exact test for vertical prisms.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from acodwa_env.perception import scene as sc
from acodwa_env.perception.config import LightingConfig


def _hull(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Convex hull (counter-clockwise), Andrew's monotone chain."""
    pts = sorted(map(tuple, points))

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for q in seq:
            while (
                len(out) >= 2
                and (
                    (out[-1][0] - out[-2][0]) * (q[1] - out[-2][1])
                    - (out[-1][1] - out[-2][1]) * (q[0] - out[-2][0])
                )
                <= 0
            ):
                out.pop()
            out.append(q)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def in_shadows(
    fx: NDArray[np.float64], fy: NDArray[np.float64], objects: NDArray[np.float64],
    lighting: LightingConfig,
) -> NDArray[np.float32]:  # fmt: skip
    """1 where a floor point lies in the cast shadow of any object (swept footprint)."""
    out = np.zeros(fx.shape, dtype=np.float32)
    cot = 1.0 / math.tan(lighting.light_elevation)
    ldir = np.array([math.cos(lighting.light_azimuth), math.sin(lighting.light_azimuth)])
    for obj in objects:
        fp = sc.footprint_polygon(obj)
        poly = _hull(np.concatenate([fp, fp - obj[5] * cot * ldir]))
        x0, y0 = poly.min(axis=0)
        x1, y1 = poly.max(axis=0)
        cand = np.flatnonzero((fx >= x0) & (fx <= x1) & (fy >= y0) & (fy <= y1))
        if cand.size == 0:
            continue
        px, py = fx[cand], fy[cand]
        inside = np.ones(cand.size, dtype=bool)
        for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            inside &= (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]) >= 0
        out[cand[inside]] = 1.0
    return out


def albedo(
    mat: int, fu: NDArray[np.float64], z: NDArray[np.float64], top: NDArray[np.bool_],
    z1: NDArray[np.float64],
) -> NDArray[np.float64]:  # fmt: skip
    """Grey albedo of hits on material ``mat`` from face coordinate ``fu`` and height ``z``."""
    if mat == sc.SHELF:
        beam = (np.mod(z, 0.5) < 0.07) | (np.mod(fu, 2.5) < 0.08)
        goods = 0.3 + 0.25 * np.mod(np.floor(fu / 0.45) * 7 + np.floor(z / 0.5) * 3, 4) / 3
        return np.where(beam, 0.72, goods)
    if mat == sc.WALL:
        return np.asarray(0.66 + 0.05 * (np.mod(fu, 3.0) < 0.1), dtype=np.float64)
    if mat == sc.ROBOT:
        rob = np.where(z < 0.07, 0.04, np.where((z > 0.2) & (z < 0.29), 0.92, 0.1))
        return np.where(top, 0.1, rob)
    if mat == sc.WORKER_BODY:
        vest = np.where(np.abs(z - 1.1) < 0.05, 0.99, 0.85)
        return np.where(z < 0.82, 0.08, vest)
    if mat == sc.WORKER_HEAD:
        return np.where(z > z1 - 0.08, 0.15, 0.55)
    mesh = np.where(np.mod(fu, 0.1) < 0.035, 0.85, 0.1)
    cart = np.where(z > z1 - 0.07, 0.85, np.where(z < 0.15, 0.1, mesh))
    return np.where(top, 0.8, cart)
