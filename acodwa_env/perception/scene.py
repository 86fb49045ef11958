"""3-D scene of the synthetic camera: shelves from the floor plan, dynamic objects, materials.

Everything the renderer draws is a vertical prism standing on (or stacked above) the floor: an
oriented box or a cylinder with a height range ``[z0, z1]``. Shelves are the layout's occupied
cells merged into maximal rectangles and extruded to ``shelf_height``; optional perimeter walls
close the room. Dynamic objects arrive as rows ``(x, y, theta, length, width, height, class)``.

Object classes (default sizes in metres, length x width x height):

=======  ===============  =============================================================
robot    0.7 x 0.5 x 0.4  dark box with a bright band and a dark bumper
worker   0.5 x 0.5 x 1.7  cylinder: dark trousers, high-visibility vest with a stripe, head
cart     1.0 x 0.6 x 1.0  box with a wire-mesh texture (vertical bars) and a top rail
=======  ===============  =============================================================
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.layouts.layout import Layout

CLASSES: tuple[str, ...] = ("robot", "worker", "cart")
CLASS_SIZES: dict[str, tuple[float, float, float]] = {
    "robot": (0.7, 0.5, 0.4),
    "worker": (0.5, 0.5, 1.7),
    "cart": (1.0, 0.6, 1.0),
}
#: Materials (indices into the renderer's shading functions).
SHELF, WALL, ROBOT, WORKER_BODY, WORKER_HEAD, CART = range(6)
BOX, CYLINDER = 0, 1


@dataclass(frozen=True)
class Primitives:
    """Struct of arrays of vertical prisms (length n each).

    Attributes:
        kind: BOX or CYLINDER.
        cx, cy: footprint centre, m (world frame).
        cos, sin: footprint orientation (boxes).
        hx, hy: half length and half width (cylinder radius in ``hx``), m.
        z0, z1: height range, m.
        material: material index.
        obj: dynamic object index, or -1 for static structure.
    """

    kind: NDArray[np.int64]
    cx: NDArray[np.float64]
    cy: NDArray[np.float64]
    cos: NDArray[np.float64]
    sin: NDArray[np.float64]
    hx: NDArray[np.float64]
    hy: NDArray[np.float64]
    z0: NDArray[np.float64]
    z1: NDArray[np.float64]
    material: NDArray[np.int64]
    obj: NDArray[np.int64]

    @property
    def n(self) -> int:
        """Number of prisms."""
        return int(self.kind.size)

    @staticmethod
    def from_rows(rows: Sequence[tuple[float, ...]]) -> Primitives:
        """Builds from rows ``(kind, cx, cy, theta, hx, hy, z0, z1, material, obj)``."""
        a = np.asarray(rows, dtype=np.float64).reshape(-1, 10)
        return Primitives(
            kind=a[:, 0].astype(np.int64),
            cx=a[:, 1],
            cy=a[:, 2],
            cos=np.cos(a[:, 3]),
            sin=np.sin(a[:, 3]),
            hx=a[:, 4],
            hy=a[:, 5],
            z0=a[:, 6],
            z1=a[:, 7],
            material=a[:, 8].astype(np.int64),
            obj=a[:, 9].astype(np.int64),
        )

    def concat(self, other: Primitives) -> Primitives:
        """Both sets of prisms in one."""
        return Primitives(
            **{k: np.concatenate([getattr(self, k), getattr(other, k)]) for k in _FIELDS}
        )


_FIELDS = ("kind", "cx", "cy", "cos", "sin", "hx", "hy", "z0", "z1", "material", "obj")


def merge_rectangles(occupied: NDArray[np.bool_]) -> list[tuple[int, int, int, int]]:
    """Covers the occupied cells with rectangles, merging equal row runs vertically.

    Args:
        occupied: (height, width) bool array, ``occupied[iy, ix]`` with iy from the bottom.

    Returns:
        Rectangles ``(ix0, iy0, ix1, iy1)`` in cells, end-exclusive.
    """
    done: list[tuple[int, int, int, int]] = []
    active: dict[tuple[int, int], int] = {}  # (ix0, ix1) -> iy0 of the open rectangle
    for iy in range(occupied.shape[0] + 1):
        runs: set[tuple[int, int]] = set()
        if iy < occupied.shape[0]:
            row = np.concatenate([[False], occupied[iy], [False]]).astype(np.int8)
            edges = np.flatnonzero(np.diff(row))
            runs = {(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)}
        for key in list(active):
            if key not in runs:
                done.append((key[0], active.pop(key), key[1], iy))
        for key in runs:
            active.setdefault(key, iy)
    return sorted(done)


def static_primitives(
    layout: Layout, *, shelf_height: float = 2.0, walls: bool = True, wall_height: float = 3.0
) -> Primitives:
    """Shelves (merged occupied cells) and perimeter walls of ``layout`` as prisms.

    Args:
        layout: the floor plan.
        shelf_height: height of the shelves, m.
        walls: add four walls just outside the grid extent.
        wall_height: height of the walls, m.

    Returns:
        The static prisms (``obj`` = -1).
    """
    g = layout.grid
    res = g.resolution
    ox, oy = g.origin
    rows: list[tuple[float, ...]] = []
    for ix0, iy0, ix1, iy1 in merge_rectangles(g.occupied):
        cx = ox + 0.5 * (ix0 + ix1) * res
        cy = oy + 0.5 * (iy0 + iy1) * res
        hx, hy = 0.5 * (ix1 - ix0) * res, 0.5 * (iy1 - iy0) * res
        rows.append((BOX, cx, cy, 0.0, hx, hy, 0.0, shelf_height, SHELF, -1))
    if walls:
        x0, y0, x1, y1 = g.extent
        t = 0.2
        mx, my = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        hw, hh = 0.5 * (x1 - x0) + t, 0.5 * (y1 - y0) + t
        rows += [
            (BOX, mx, y0 - 0.5 * t, 0.0, hw, 0.5 * t, 0.0, wall_height, WALL, -1),
            (BOX, mx, y1 + 0.5 * t, 0.0, hw, 0.5 * t, 0.0, wall_height, WALL, -1),
            (BOX, x0 - 0.5 * t, my, 0.0, 0.5 * t, hh, 0.0, wall_height, WALL, -1),
            (BOX, x1 + 0.5 * t, my, 0.0, 0.5 * t, hh, 0.0, wall_height, WALL, -1),
        ]
    return Primitives.from_rows(rows)


def as_object_array(objects: ArrayLike | Sequence[Sequence[object]] | None) -> NDArray[np.float64]:
    """Normalises dynamic objects to an (n, 7) array ``x, y, theta, length, width, height, cls``.

    Args:
        objects: rows ``(x, y, theta, length, width, height, class)`` with ``class`` a name in
            :data:`CLASSES` or its index; ``None`` or empty for no objects.

    Returns:
        The float array (class as its index).

    Raises:
        ConfigError: on a wrong row length, an unknown class, a non-finite value or a size <= 0.
    """
    if objects is None:
        return np.zeros((0, 7))
    rows: Any = objects if isinstance(objects, np.ndarray) else list(cast(Any, objects))
    if len(rows) == 0:
        return np.zeros((0, 7))
    out = np.zeros((len(rows), 7))
    for i, row in enumerate(rows):
        r = list(row)
        if len(r) != 7:
            raise ConfigError(
                f"dynamic object {i} has {len(r)} fields; give (x, y, theta, length, width, "
                "height, class)"
            )
        cls = r[6]
        if isinstance(cls, str):
            if cls not in CLASSES:
                raise ConfigError(
                    f"dynamic object {i}: unknown class {cls!r}; use one of {CLASSES}"
                )
            cls = CLASSES.index(cls)
        try:
            out[i] = [float(v) for v in r[:6]] + [float(cls)]
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"dynamic object {i}: non-numeric field in {r!r}") from exc
    if not np.isfinite(out).all():
        raise ConfigError("dynamic objects contain NaN or inf; pass finite poses and sizes")
    if (out[:, 3:6] <= 0).any():
        raise ConfigError("dynamic object sizes (length, width, height) must be positive")
    if not np.isin(out[:, 6], np.arange(len(CLASSES))).all():
        raise ConfigError(f"dynamic object class indices must be in 0..{len(CLASSES) - 1}")
    return out


def make_object(
    cls: str, x: float, y: float, theta: float = 0.0
) -> tuple[float, float, float, float, float, float, int]:
    """A dynamic-object row of class ``cls`` with its default size."""
    if cls not in CLASS_SIZES:
        raise ConfigError(f"unknown class {cls!r}; use one of {CLASSES}")
    length, width, height = CLASS_SIZES[cls]
    return (x, y, theta, length, width, height, CLASSES.index(cls))


def object_primitives(objects: NDArray[np.float64]) -> Primitives:
    """Prisms of the dynamic objects (see the class table in the module docstring)."""
    rows: list[tuple[float, ...]] = []
    for i, (x, y, th, length, width, height, c) in enumerate(objects):
        name = CLASSES[int(c)]
        if name == "worker":
            r = 0.5 * min(length, width)
            zb = 0.86 * height
            rows.append((CYLINDER, x, y, 0.0, r, r, 0.0, zb, WORKER_BODY, i))
            rows.append((CYLINDER, x, y, 0.0, 0.45 * r, 0.45 * r, zb, height, WORKER_HEAD, i))
        else:
            mat = ROBOT if name == "robot" else CART
            rows.append((BOX, x, y, th, 0.5 * length, 0.5 * width, 0.0, height, mat, i))
    return Primitives.from_rows(rows)


def footprint_polygon(obj: NDArray[np.float64]) -> NDArray[np.float64]:
    """Footprint outline of one object row, (k, 2) world points (octagon for workers)."""
    x, y, th, length, width, _, c = obj
    if CLASSES[int(c)] == "worker":
        r = 0.5 * min(length, width) / math.cos(math.pi / 8)
        a = np.arange(8) * (math.pi / 4) + math.pi / 8
        return np.stack([x + r * np.cos(a), y + r * np.sin(a)], axis=1)
    hl, hw = 0.5 * length, 0.5 * width
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    c, s = math.cos(th), math.sin(th)
    return np.stack(
        [x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]], 1
    )
