"""Seeded warehouse layout generator: maps nobody tuned a planner on.

``generate_layout(seed, **params)`` draws a rectangular or L-shaped site of 20-45 m a side on a
grid of 0.5 m cells (:data:`CELL_SIZE`: the finest step at which 1.5 m aisles exist), with

- rows of shelf blocks of varied depth (1-2.5 m) and length (4-12 m), rows either sharing the
  site's bays or staggered, separated by aisles of 1.5-3 m and crossed by cross aisles of 1.5-3 m;
- a perimeter aisle of 1.5-3 m on three sides and an open staging area (3-6 m) on the fourth, with
  the drop-off stations (``S``) one cell off its wall and building pillars standing in it;
- irregular outlines: one-cell kinks (bumps and recesses) on shelf faces, dead-end aisles
  (an aisle closed at one end), free-standing pillars in the aisles, an optional cut-out corner.

Every feature is tried and kept only if the map still satisfies the **passage rule**: every free
cell lies in a free 3 x 3 cell (1.5 m) square, the cells whose centre is at least the 0.43 m
bounding radius of the 0.7 x 0.5 m robot from every shelf (where it fits at any heading) form one
4-connected region, and every station is the centre of a free 1.5 m square (0.75 m from every
shelf). So the robot can drive and turn in place through every passage (the narrowest are 1.5 m
wide, 0.64 m more than the robot's 0.86 m diagonal), and every free cell is reachable from every
other. The finished map is checked once
more with the grid's own search (:meth:`OccupancyGrid.reachable_from`).

The same seed and parameters give the same map. Command line::

    python -m acodwa_env.layouts --seed 3 --out maps/
    python -m acodwa_env.layouts --seeds 0:4 --preview docs/img/generated_layouts.png
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from scipy import ndimage

from acodwa_env.config import RobotConfig, format_validation_error
from acodwa_env.errors import ConfigError, LayoutError
from acodwa_env.grid import OccupancyGrid
from acodwa_env.layouts.layout import Layout

#: Cell edge of generated maps, m. 1.5 m aisles need a cell that divides 1.5 m; 0.5 m keeps a
#: 45 m site at 90 x 90 cells.
CELL_SIZE = 0.5
#: Narrowest passage the generator leaves, in cells (1.5 m).
MIN_PASSAGE_CELLS = 3
#: Bounding radius of the 0.7 x 0.5 m robot, m: it fits at any heading where the clearance is this.
ROBOT_RADIUS = RobotConfig().radius
#: Bounds of a site side, m.
SITE_BOUNDS = (20.0, 45.0)
#: Bounds of every aisle width (aisles, cross aisles, the perimeter aisle), m.
AISLE_BOUNDS = (1.5, 3.0)

#: Layout seeds for development and tuning (tests use only these).
TUNING_SEEDS = range(0, 100)
#: Layout seeds for reported figures only; no parameter is chosen while looking at them.
EVALUATION_SEEDS = range(1000, 1100)

Range = tuple[float, float]
_SQUARE = np.ones((MIN_PASSAGE_CELLS, MIN_PASSAGE_CELLS), dtype=bool)
_FOUR = ndimage.generate_binary_structure(2, 1)


class GeneratorParams(BaseModel):
    """Parameters of :func:`generate_layout`; every range is (low, high), in metres or counts.

    Lengths are drawn in whole cells of :data:`CELL_SIZE`, so every bound must be a multiple of
    0.5 m.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    width: Range = Field((20.0, 45.0), description="site width (x), m, within 20-45")
    height: Range = Field((20.0, 45.0), description="site height (y), m, within 20-45")
    aisle_width: Range = Field((1.5, 3.0), description="aisle between shelf rows, m, 1.5-3")
    cross_aisle_width: Range = Field((1.5, 3.0), description="cross aisle, m, 1.5-3")
    perimeter_width: Range = Field((1.5, 3.0), description="aisle along the walls, m, 1.5-3")
    shelf_depth: Range = Field((1.0, 2.5), description="shelf block depth, m, 1-5")
    shelf_length: Range = Field((4.0, 12.0), description="shelf block length, m, 2-20")
    staging_depth: Range = Field((3.0, 6.0), description="staging area with the stations, m, 2-10")
    n_stations: tuple[int, int] = Field((2, 6), description="drop-off stations, 1-20")
    stagger_probability: float = Field(
        0.3, ge=0, le=1, description="chance that a shelf row has its own bays"
    )
    kink_probability: float = Field(0.4, ge=0, le=1, description="chance of a kink per block")
    dead_end_probability: float = Field(
        0.2, ge=0, le=1, description="chance that an aisle is closed at one end"
    )
    n_pillars: tuple[int, int] = Field((2, 6), description="free-standing pillars, 0-40")
    cutout_probability: float = Field(
        0.5, ge=0, le=1, description="chance of a blocked corner (L-shaped site)"
    )

    @model_validator(mode="after")
    def _check_ranges(self) -> GeneratorParams:
        bounds: dict[str, Range] = {
            "width": SITE_BOUNDS,
            "height": SITE_BOUNDS,
            "aisle_width": AISLE_BOUNDS,
            "cross_aisle_width": AISLE_BOUNDS,
            "perimeter_width": AISLE_BOUNDS,
            "shelf_depth": (1.0, 5.0),
            "shelf_length": (2.0, 20.0),
            "staging_depth": (2.0, 10.0),
            "n_stations": (1, 20),
            "n_pillars": (0, 40),
        }
        for key, (lo_ok, hi_ok) in bounds.items():
            lo, hi = getattr(self, key)
            if not lo_ok <= lo <= hi <= hi_ok:
                raise ValueError(
                    f"{key} = ({lo}, {hi}) must satisfy {lo_ok} <= low <= high <= {hi_ok}"
                )
            if key in ("n_stations", "n_pillars"):
                continue
            for v in (lo, hi):
                if abs(v / CELL_SIZE - round(v / CELL_SIZE)) > 1e-9:
                    raise ValueError(
                        f"{key} = ({lo}, {hi}): {v} is not a multiple of {CELL_SIZE} m"
                    )
        return self


def _cells(r: Range) -> tuple[int, int]:
    """A metre range as a cell range."""
    return round(r[0] / CELL_SIZE), round(r[1] / CELL_SIZE)


def _draw(rng: np.random.Generator, r: tuple[int, int]) -> int:
    """A uniform integer in the closed range ``r``."""
    return int(rng.integers(r[0], r[1] + 1))


def partition(
    length: int,
    block: tuple[int, int],
    gap: tuple[int, int],
    end_gap: tuple[int, int],
    rng: np.random.Generator,
) -> list[tuple[int, int, bool]] | None:
    """Splits ``length`` cells into blocks and gaps: block, gap, block, ..., block, end gap.

    The number of blocks is drawn among those that fit, each segment's size is drawn in its range,
    then cells are added to or taken from random segments (within their ranges) until the
    segments fill ``length`` exactly.

    Args:
        length: cells to fill.
        block: block size range, cells.
        gap: range of the gaps between blocks, cells.
        end_gap: range of the gap after the last block, cells.
        rng: the generator's stream.

    Returns:
        The segments as (start, size, is_block) from 0, or None when no block count fits.
    """
    fits = [
        n
        for n in range(1, length // max(block[0], 1) + 1)
        if n * block[0] + (n - 1) * gap[0] + end_gap[0]
        <= length
        <= n * block[1] + (n - 1) * gap[1] + end_gap[1]
    ]
    if not fits:
        return None
    n = int(rng.choice(fits))
    ranges = [block if i % 2 == 0 else gap for i in range(2 * n - 1)] + [end_gap]
    sizes = [_draw(rng, r) for r in ranges]
    while (excess := sum(sizes) - length) != 0:
        step = -1 if excess > 0 else 1
        ok = [i for i, (s, r) in enumerate(zip(sizes, ranges, strict=True))
              if r[0] <= s + step <= r[1]]  # fmt: skip
        sizes[int(rng.choice(ok))] += step
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    return [(int(starts[i]), sizes[i], i % 2 == 0 and i < 2 * n - 1) for i in range(2 * n)]


def passage_rule_holds(free: NDArray[np.bool_], stations: Sequence[tuple[int, int]] = ()) -> bool:
    """The generator's passage rule on a free-cell mask (``free[iy, ix]``, 0.5 m cells).

    Every free cell lies in a free 3 x 3 square; the cells where the robot fits at any heading
    (centre at least its bounding radius from every shelf and the site edge) form one
    4-connected region, and every station is the centre of a free 3 x 3 square.

    Args:
        free: True where the floor is free; outside the array counts as wall.
        stations: station cells (ix, iy).

    Returns:
        Whether the rule holds.
    """
    centres = ndimage.binary_erosion(free, _SQUARE, border_value=0)
    covered = ndimage.binary_dilation(centres, _SQUARE)
    if (free & ~covered).any() or not all(centres[y, x] for x, y in stations):
        return False
    roomy = ~OccupancyGrid(~free, CELL_SIZE).inflated(ROBOT_RADIUS).occupied
    _, n = ndimage.label(roomy, _FOUR)
    return n == 1


@dataclass
class LayoutPlan:
    """What :func:`generate_layout` drew, in cells (before the optional transposition).

    Attributes:
        width: site width, cells.
        height: site height, cells.
        staging: depth of the staging area along the west wall, cells.
        aisles: (y start, width) of every free band across the shelf rows: the bottom perimeter
            aisle, the aisles between rows, the top perimeter aisle.
        cross_aisles: per shelf row, (x start, width) of the gaps between its blocks and of the
            east perimeter aisle.
        rows: per shelf row, its blocks as (x0, y0, x1, y1).
        kinks: kinks kept.
        dead_ends: aisles closed at one end.
        pillars: free-standing pillars.
        cutout: whether a corner is blocked.
        transposed: whether the map was transposed at the end (rows along y).
    """

    width: int
    height: int
    staging: int
    aisles: list[tuple[int, int]] = field(default_factory=list)
    cross_aisles: list[list[tuple[int, int]]] = field(default_factory=list)
    rows: list[list[tuple[int, int, int, int]]] = field(default_factory=list)
    kinks: int = 0
    dead_ends: int = 0
    pillars: int = 0
    cutout: bool = False
    transposed: bool = False


class _Builder:
    """Holds the occupancy under construction; each feature is kept only if the rule holds."""

    def __init__(self, width: int, height: int, rng: np.random.Generator) -> None:
        self.occ = np.zeros((height, width), dtype=bool)
        self.rng = rng
        self.stations: list[tuple[int, int]] = []

    def fill(self, x0: int, y0: int, x1: int, y1: int, value: bool = True) -> None:
        """Sets the cells [x0, x1) x [y0, y1) (clipped to the site)."""
        h, w = self.occ.shape
        self.occ[max(y0, 0) : min(y1, h), max(x0, 0) : min(x1, w)] = value

    def attempt(self, *rects: tuple[int, int, int, int, bool]) -> bool:
        """Applies ``(x0, y0, x1, y1, value)`` fills; reverts them unless the rule holds."""
        before = self.occ.copy()
        for x0, y0, x1, y1, value in rects:
            self.fill(x0, y0, x1, y1, value)
        if passage_rule_holds(~self.occ, self.stations):
            return True
        self.occ = before
        return False


def _shelf_rows(b: _Builder, p: GeneratorParams, plan: LayoutPlan, x_lo: int, y_lo: int) -> None:
    """Places the shelf rows inside [x_lo, width) x [y_lo, height) and records them in ``plan``.

    Raises:
        LayoutError: if the site cannot hold one shelf row (parameters too tight).
    """
    rng = b.rng
    x_hi, y_hi = plan.width, plan.height
    aisle, cross, perim = (
        _cells(p.aisle_width),
        _cells(p.cross_aisle_width),
        _cells(p.perimeter_width),
    )
    rows = partition(y_hi - y_lo, _cells(p.shelf_depth), aisle, perim, rng)
    bays = partition(x_hi - x_lo, _cells(p.shelf_length), cross, perim, rng)
    if rows is None or bays is None:
        raise LayoutError(
            f"a {plan.width * CELL_SIZE:g} x {plan.height * CELL_SIZE:g} m site holds no shelf "
            "row with these parameters; widen the site or narrow the shelf and aisle ranges"
        )
    plan.aisles.append((0, y_lo))
    for ry, depth, is_block in rows:
        if not is_block:
            plan.aisles.append((y_lo + ry, depth))
            continue
        row_bays = bays
        if rng.random() < p.stagger_probability:
            row_bays = partition(x_hi - x_lo, _cells(p.shelf_length), cross, perim, rng) or bays
        blocks = [(x_lo + bx, y_lo + ry, x_lo + bx + size, y_lo + ry + depth)
                  for bx, size, blk in row_bays if blk]  # fmt: skip
        for blk in blocks:
            b.fill(*blk)
        plan.rows.append(blocks)
        plan.cross_aisles.append([(x_lo + bx, size) for bx, size, blk in row_bays if not blk])


def _free_run(occ: NDArray[np.bool_], x: int, y: int, dx: int, dy: int) -> int:
    """Free cells from (x, y) on in direction (dx, dy) up to a shelf or the site edge."""
    h, w = occ.shape
    n = 0
    while 0 <= x < w and 0 <= y < h and not occ[y, x]:
        n, x, y = n + 1, x + dx, y + dy
    return n


def _kinks(b: _Builder, p: GeneratorParams, plan: LayoutPlan) -> None:
    """One-cell bumps and recesses on block faces, kept where passages stay 1.5-3 m wide.

    A recess is kept only if the free run across it (recess plus aisle) stays within the widest
    aisle, so no aisle widens beyond 3 m; a bump only if the passage rule holds (>= 1.5 m).
    """
    rng = b.rng
    widest = _cells(AISLE_BOUNDS)[1]
    for x0, y0, x1, y1 in (blk for row in plan.rows for blk in row):
        if rng.random() >= p.kink_probability:
            continue
        face = int(rng.integers(4))  # 0 bottom, 1 top, 2 left end, 3 right end
        bump = rng.random() < 0.5
        span = (x0, x1) if face < 2 else (y0, y1)
        lo_len = 1 if bump else MIN_PASSAGE_CELLS
        if span[1] - span[0] < lo_len + 2:
            continue
        n = int(rng.integers(lo_len, min(span[1] - span[0] - 2, 6) + 1))
        s = int(rng.integers(span[0] + 1, span[1] - n))
        # rect, then the first free cell outside the face and the outward direction
        if face == 0:
            rect, out, d = (
                ((s, y0 - 1, s + n, y0) if bump else (s, y0, s + n, y0 + 1)),
                (s, y0 - 1),
                (0, -1),
            )
        elif face == 1:
            rect, out, d = (
                ((s, y1, s + n, y1 + 1) if bump else (s, y1 - 1, s + n, y1)),
                (s, y1),
                (0, 1),
            )
        elif face == 2:
            rect, out, d = (
                ((x0 - 1, s, x0, s + n) if bump else (x0, s, x0 + 1, s + n)),
                (x0 - 1, s),
                (-1, 0),
            )
        else:
            rect, out, d = (
                ((x1, s, x1 + 1, s + n) if bump else (x1 - 1, s, x1, s + n)),
                (x1, s),
                (1, 0),
            )
        if not bump:
            ox, oy = out
            along = (1, 0) if face < 2 else (0, 1)
            runs = [_free_run(b.occ, ox + k * along[0], oy + k * along[1], *d) for k in range(n)]
            if max(runs) + 1 > widest:
                continue
        plan.kinks += b.attempt((*rect, bump))


def _dead_ends(b: _Builder, p: GeneratorParams, plan: LayoutPlan) -> None:
    """Closes aisles at one end: a wall across the aisle at the outer end of a block."""
    rng = b.rng
    for lower, upper in zip(plan.rows[:-1], plan.rows[1:], strict=False):
        if rng.random() >= p.dead_end_probability:
            continue
        y0, y1 = lower[0][3], upper[0][1]  # the aisle between the two rows
        if rng.random() < 0.5:
            x = max(lower[0][0], upper[0][0])
            plan.dead_ends += b.attempt((x, y0, x + 1, y1, True))
        else:
            x = min(lower[-1][2], upper[-1][2])
            plan.dead_ends += b.attempt((x - 1, y0, x, y1, True))


def _pillars(b: _Builder, count: int, plan: LayoutPlan) -> None:
    """Free-standing 0.5 m or 1 m square pillars anywhere passages stay >= 1.5 m wide."""
    rng = b.rng
    tries = 0
    while plan.pillars < count and tries < 20 * max(count, 1):
        tries += 1
        size = 1 if rng.random() < 0.5 else 2
        x = int(rng.integers(0, plan.width - size + 1))
        y = int(rng.integers(0, plan.height - size + 1))
        around = b.occ[max(y - 1, 0) : y + size + 1, max(x - 1, 0) : x + size + 1]
        if around.any():  # free-standing: one touching a shelf would only be a kink
            continue
        plan.pillars += b.attempt((x, y, x + size, y + size, True))


def generate_layout(seed: int, **params: Any) -> Layout:
    """A seeded warehouse layout (0.5 m cells, stations ``S``); see the module docstring.

    Args:
        seed: non-negative integer; the same seed and params give the same map.
        **params: :class:`GeneratorParams` fields (ranges as (low, high)).

    Returns:
        The layout, named ``generated_<seed>``, with its stations.

    Raises:
        ConfigError: for a negative or non-integer seed, or invalid params (each key named).
        LayoutError: if the parameters leave no room for a shelf row.
    """
    return generate_with_plan(seed, **params)[0]


def generate_with_plan(seed: int, **params: Any) -> tuple[Layout, LayoutPlan]:
    """:func:`generate_layout` and the :class:`LayoutPlan` it drew (for tests and previews)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"layout seed must be a non-negative integer, got {seed!r}")
    try:
        p = GeneratorParams(**params)
    except ValidationError as exc:
        raise ConfigError(
            format_validation_error(exc, what="layout generator parameters")
        ) from None
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x1A7]))
    w, h = _draw(rng, _cells(p.width)), _draw(rng, _cells(p.height))
    plan = LayoutPlan(w, h, _draw(rng, _cells(p.staging_depth)))
    b = _Builder(w, h, rng)
    # drop-off stations one cell off the west wall, spread over its length, 1.5 m apart or more
    n_st = min(_draw(rng, p.n_stations), max((h - 4) // MIN_PASSAGE_CELLS, 1))
    b.stations = [(1, int(y)) for y in np.rint(np.linspace(2, h - 3, num=n_st))]
    _shelf_rows(b, p, plan, plan.staging, _draw(rng, _cells(p.perimeter_width)))
    if not passage_rule_holds(~b.occ, b.stations):
        raise LayoutError(f"generated layout {seed}: the shelf rows break the passage rule")
    if rng.random() < p.cutout_probability:  # a blocked corner on the east side
        cw, ch = _draw(rng, (8, max(w // 4, 8))), _draw(rng, (8, max(h // 4, 8)))
        top = rng.random() < 0.5
        ya, yb = (h - ch, h) if top else (0, ch)
        band = _draw(rng, _cells(p.perimeter_width))
        clear = (w - cw - band, ya - band if top else 0, w, h if top else yb + band, False)
        plan.cutout = b.attempt(clear, (w - cw, ya, w, yb, True))
    _kinks(b, p, plan)
    _dead_ends(b, p, plan)
    _pillars(b, _draw(rng, p.n_pillars), plan)
    if rng.random() < 0.5:  # rows along y instead of x
        plan.transposed = True
        b.occ = b.occ.T.copy()
        b.stations = [(y, x) for x, y in b.stations]
    grid = OccupancyGrid(b.occ, resolution=CELL_SIZE)
    stations = np.array(b.stations, dtype=np.int64).reshape(-1, 2)
    _check_connected(grid, stations, seed)
    return Layout(f"generated_{seed}", grid, stations), plan


def _check_connected(grid: OccupancyGrid, stations: NDArray[np.int64], seed: int) -> None:
    """Every free cell reachable from the first station, with the grid's own search."""
    start = (int(stations[0, 0]), int(stations[0, 1]))
    reach = grid.reachable_from(start)
    if (~grid.occupied & ~reach).any():
        raise LayoutError(f"generated layout {seed}: some free cells are unreachable")


def save_preview(seeds: Sequence[int], path: str | Path, **params: Any) -> Path:
    """Draws the layouts of ``seeds`` side by side into a PNG (needs matplotlib).

    Args:
        seeds: layout seeds.
        path: the PNG file.
        **params: generator parameters.

    Returns:
        The path written.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise ConfigError("the preview needs matplotlib: pip install matplotlib") from exc
    cols = min(len(seeds), 4)
    rows = math.ceil(len(seeds) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 4 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, seed in zip(axes.ravel(), seeds, strict=False):
        lay = generate_layout(seed, **params)
        g = lay.grid
        ax.imshow(g.occupied, origin="lower", cmap="Greys", extent=g.extent[0::2] + g.extent[1::2])
        st = g.cells_to_world(lay.stations)
        ax.plot(st[:, 0], st[:, 1], "s", color="tab:red", ms=4)
        ax.set_title(f"seed {seed}: {g.width * g.resolution:g} x {g.height * g.resolution:g} m")
        ax.set_axis_on()
        ax.set_aspect("equal")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
