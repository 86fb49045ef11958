"""Layout loaders: packaged names, ASCII maps, MovingAI ``.map``/``.scen`` and Nav2 maps.

ASCII maps (one character a cell, first line = top row):

======  ======================================================
``.``   free floor (``G`` and ``P`` are free too)
``#``   shelf or wall (``@``, ``T``, ``O`` are accepted as well)
``S``   free cell that is a drop-off station (handling mode)
======  ======================================================

MovingAI maps follow Sturtevant (2012): four header lines (``type octile``, ``height H``,
``width W``, ``map``), then H rows of W characters, (0, 0) the upper-left cell. Nav2
``map_server`` maps are a YAML file (``image``, ``resolution``, ``origin``, ``negate``,
``occupied_thresh``, ``free_thresh``) next to a PGM or PNG image; unknown cells count as
occupied.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from acodwa_env.errors import LayoutError
from acodwa_env.grid import Cell, OccupancyGrid
from acodwa_env.layouts.generator import generate_layout
from acodwa_env.layouts.layout import BLOCKED_CHARS, FREE_CHARS, STATION_CHAR, Layout


@dataclass(frozen=True)
class ScenarioTask:
    """One row of a MovingAI ``.scen`` file, in this package's cell convention.

    Attributes:
        start: start cell (ix, iy), iy counted from the bottom.
        goal: goal cell (ix, iy).
        optimal_length: the file's octile shortest-path length, in cells.
        line: the row's line number in the file (1 = the ``version`` line).
    """

    start: Cell
    goal: Cell
    optimal_length: float
    line: int = 0

    def file_xy(self, cell: Cell, height: int) -> tuple[int, int]:
        """``cell`` as the file writes it: (x, y) with y counted from the top row."""
        return cell[0], height - 1 - cell[1]


def _read_text(path: Path) -> str:
    """Reads a map file as UTF-8 text; unreadable files are LayoutErrors naming the path."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise LayoutError(
            f"{path}: not a UTF-8 text file ({exc.reason} at byte {exc.start})"
        ) from None
    except OSError as exc:
        raise LayoutError(
            f"{path}: cannot be read ({exc.strerror or exc}); give a map file"
        ) from None


def _number(path: Path, key: str, value: object, *, positive: bool = False) -> float:
    """A finite float from a YAML value, else a LayoutError naming the key."""
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise LayoutError(f"{path}: {key} must be a number, got {value!r}") from None
    if not math.isfinite(out) or (positive and out <= 0):
        raise LayoutError(
            f"{path}: {key} must be a finite{' positive' if positive else ''} number, got {value!r}"
        )
    return out


MOVINGAI_PACKAGE = "acodwa_env.layouts.movingai"


def packaged_layouts() -> list[str]:
    """Names of the layouts that ship with the package.

    The ASCII layouts, and the two MovingAI warehouse maps of ``acodwa_env/layouts/movingai/``
    (Sturtevant 2012; attribution in its README) under their file stems.
    """
    root = resources.files("acodwa_env.layouts")
    ascii_names = [p.name[:-4] for p in root.iterdir() if p.name.endswith(".txt")]
    movingai = resources.files(MOVINGAI_PACKAGE)
    map_names = [p.name[:-4] for p in movingai.iterdir() if p.name.endswith(".map")]
    return sorted(ascii_names + map_names)


def packaged_file(name: str) -> Path:
    """The path of a file shipped in ``acodwa_env/layouts/movingai/`` (a ``.map`` or ``.scen``).

    Raises:
        LayoutError: naming the files that do ship, if ``name`` is not one of them.
    """
    movingai = resources.files(MOVINGAI_PACKAGE)
    shipped = sorted(p.name for p in movingai.iterdir() if p.name.endswith((".map", ".scen")))
    if name not in shipped:
        raise LayoutError(f"{name!r} is not a packaged MovingAI file; packaged: {shipped}")
    return Path(str(movingai.joinpath(name)))


def parse_ascii(text: str, *, name: str = "ascii", resolution: float = 1.0) -> Layout:
    """Parses an ASCII map (first line = top row) into a :class:`Layout`.

    Args:
        text: the map, one character a cell.
        name: name given to the layout.
        resolution: cell size in metres.

    Returns:
        The layout.

    Raises:
        LayoutError: on an empty map, ragged rows or unknown characters.
    """
    rows = [line.rstrip("\r") for line in text.strip("\n").split("\n")]
    rows = [r for r in rows if r.strip() != ""]
    if not rows:
        raise LayoutError(f"layout {name!r} is empty; give at least one row of cells")
    width = len(rows[0])
    occ = np.zeros((len(rows), width), dtype=bool)
    stations: list[Cell] = []
    h = len(rows)
    for r, line in enumerate(rows):
        if len(line) != width:
            raise LayoutError(
                f"layout {name!r} is not rectangular: row {r + 1} has {len(line)} cells, "
                f"row 1 has {width}; pad every row to the same width"
            )
        for c, ch in enumerate(line):
            if ch in BLOCKED_CHARS:
                occ[r, c] = True
            elif ch == STATION_CHAR:
                stations.append((c, h - 1 - r))
            elif ch not in FREE_CHARS:
                raise LayoutError(
                    f"layout {name!r} row {r + 1} column {c + 1}: unknown cell {ch!r}; use one of "
                    f"{''.join(sorted(FREE_CHARS | BLOCKED_CHARS))}"
                )
    grid = OccupancyGrid(occ[::-1].copy(), resolution=resolution)
    if not (~grid.occupied).any():
        raise LayoutError(f"layout {name!r} has no free cell")
    return Layout(name, grid, np.array(stations, dtype=np.int64).reshape(-1, 2))


def read_movingai_map(path: str | Path, *, resolution: float = 1.0) -> Layout:
    """Reads a MovingAI ``.map`` file.

    Args:
        path: the file.
        resolution: metres per cell.

    Returns:
        The layout (stations empty).

    Raises:
        LayoutError: on a damaged header or body.
    """
    path = Path(path)
    lines = _read_text(path).splitlines()
    if len(lines) < 4:
        raise LayoutError(f"{path}: a MovingAI map needs 4 header lines, found {len(lines)}")
    header: dict[str, str] = {}
    for i, line in enumerate(lines[:4]):
        parts = line.split()
        if i == 3:
            if parts != ["map"]:
                raise LayoutError(f"{path} line 4: expected 'map', got {line!r}")
            continue
        if len(parts) != 2:
            raise LayoutError(f"{path} line {i + 1}: expected 'key value', got {line!r}")
        header[parts[0]] = parts[1]
    for key in ("type", "height", "width"):
        if key not in header:
            raise LayoutError(f"{path}: header lacks {key!r}; found {sorted(header)}")
    if header["type"] != "octile":
        raise LayoutError(f"{path}: map type {header['type']!r} unsupported; only 'octile'")
    try:
        h, w = int(header["height"]), int(header["width"])
    except ValueError as exc:
        raise LayoutError(f"{path}: height/width must be integers, got {header}") from exc
    if h < 1 or w < 1:
        raise LayoutError(f"{path}: height and width must be >= 1, got height {h}, width {w}")
    body = lines[4:]
    if len(body) < h:
        raise LayoutError(f"{path}: header says height {h} but only {len(body)} rows follow")
    body = body[:h]
    for r, row in enumerate(body):
        if len(row) != w:
            raise LayoutError(f"{path} map row {r + 1}: {len(row)} cells, header says width {w}")
    text = "\n".join(row.replace("W", "#").replace("S", "#") for row in body)
    return parse_ascii(text, name=path.stem, resolution=resolution)


def load_movingai_scen(path: str | Path, layout: Layout | None = None) -> list[ScenarioTask]:
    """Reads a MovingAI ``.scen`` file into tasks in this package's cell convention.

    Args:
        path: the scenario file.
        layout: if given, each row's map size is checked against it.

    Returns:
        The tasks in file order (the usual MAPF use takes the first N as N agents).

    Raises:
        LayoutError: on a damaged row, a start or goal off the row's map, or a size mismatch
            with ``layout``. (A start or goal on a blocked cell is the task's TaskError.)
    """
    path = Path(path)
    lines = _read_text(path).splitlines()
    if not lines or not lines[0].startswith("version"):
        raise LayoutError(f"{path}: a .scen file starts with 'version 1'")
    tasks: list[ScenarioTask] = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        f = line.split("\t")
        if len(f) != 9:
            raise LayoutError(f"{path} line {n}: expected 9 tab-separated fields, got {len(f)}")
        try:
            w, h = int(f[2]), int(f[3])
            sx, sy, gx, gy = (int(v) for v in f[4:8])
            opt = float(f[8])
        except ValueError as exc:
            raise LayoutError(f"{path} line {n}: non-numeric field in {line!r}") from exc
        if layout is not None and (w, h) != (layout.grid.width, layout.grid.height):
            raise LayoutError(
                f"{path} line {n}: scenario is for a {w}x{h} map, layout {layout.name!r} is "
                f"{layout.grid.width}x{layout.grid.height}"
            )
        for what, x, y in (("start", sx, sy), ("goal", gx, gy)):
            if not (0 <= x < w and 0 <= y < h):
                raise LayoutError(
                    f"{path} line {n}: {what} ({x}, {y}) is off the {w}x{h} map (x must be in "
                    f"0..{w - 1}, y in 0..{h - 1}); fix or drop the row"
                )
        tasks.append(ScenarioTask((sx, h - 1 - sy), (gx, h - 1 - gy), opt, n))
    return tasks


def _read_pgm(path: Path) -> NDArray[np.uint8]:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise LayoutError(f"{path}: cannot be read ({exc})") from None
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        if data[pos : pos + 1] == b"#":
            while pos < len(data) and data[pos : pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        start = pos
        while pos < len(data) and not data[pos : pos + 1].isspace():
            pos += 1
        if start == pos:
            raise LayoutError(f"{path}: truncated PGM header")
        tokens.append(data[start:pos])
    magic = tokens[0]
    try:
        w, h, maxval = int(tokens[1]), int(tokens[2]), int(tokens[3])
    except ValueError as exc:
        raise LayoutError(f"{path}: damaged PGM header {tokens}") from exc
    if w < 1 or h < 1 or not 0 < maxval < 65536:
        raise LayoutError(f"{path}: PGM size {w}x{h} / maxval {maxval} is invalid")
    pixels: NDArray[np.integer]
    if magic == b"P5":
        pixels = np.frombuffer(data[pos + 1 : pos + 1 + w * h], dtype=np.uint8)
    elif magic == b"P2":
        try:
            pixels = np.array(data[pos:].split(), dtype=np.int64)[: w * h]
        except ValueError:
            raise LayoutError(f"{path}: the P2 PGM body holds a non-integer value") from None
    else:
        raise LayoutError(f"{path}: not a PGM file (magic {magic!r}); use P5 or P2")
    if pixels.size != w * h:
        raise LayoutError(f"{path}: PGM body has {pixels.size} pixels, header says {w}x{h}")
    scaled = pixels.astype(np.float64) * (255.0 / max(maxval, 1))
    return scaled.reshape(h, w).astype(np.uint8)


def read_nav2_map(path: str | Path) -> Layout:
    """Reads a ROS/Nav2 ``map_server`` map (YAML plus PGM/PNG image).

    Args:
        path: the YAML file.

    Returns:
        The layout; unknown cells are occupied, the yaw of ``origin`` must be 0.

    Raises:
        LayoutError: on a missing key, a missing image or invalid thresholds.
    """
    path = Path(path)
    try:
        meta = yaml.safe_load(_read_text(path))
    except yaml.YAMLError as exc:
        raise LayoutError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(meta, dict):
        raise LayoutError(f"{path}: expected a mapping with image, resolution, origin")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise LayoutError(f"{path}: Nav2 map YAML lacks {key!r}")
    img_path = (path.parent / str(meta["image"])).resolve()
    if not img_path.exists():
        raise LayoutError(f"{path}: image {img_path} not found")
    if img_path.suffix.lower() == ".pgm":
        img = _read_pgm(img_path)
    else:
        import imageio.v3 as iio

        try:
            img = np.asarray(iio.imread(img_path))
        except Exception as exc:
            raise LayoutError(f"{path}: image {img_path} cannot be read ({exc})") from None
        if img.ndim == 3:
            img = img[..., :3].mean(axis=2)
    res = _number(path, "resolution", meta["resolution"], positive=True)
    origin = meta["origin"]
    if not (isinstance(origin, list) and len(origin) == 3):
        raise LayoutError(f"{path}: origin must be [x, y, yaw], got {origin!r}")
    ox, oy, yaw = (_number(path, f"origin[{i}]", v) for i, v in enumerate(origin))
    if abs(yaw) > 1e-9:
        raise LayoutError(f"{path}: rotated maps (yaw {yaw}) are not supported; use yaw 0")
    occ_t = _number(path, "occupied_thresh", meta.get("occupied_thresh", 0.65))
    free_t = _number(path, "free_thresh", meta.get("free_thresh", 0.25))
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise LayoutError(f"{path}: negate must be 0 or 1, got {negate!r}")
    if not (0.0 <= free_t < occ_t <= 1.0):
        raise LayoutError(f"{path}: need 0 <= free_thresh < occupied_thresh <= 1")
    p = img.astype(np.float64) / 255.0
    if not negate:
        p = 1.0 - p
    free = p < free_t
    grid = OccupancyGrid((~free)[::-1].copy(), resolution=res, origin=(ox, oy))
    if not (~grid.occupied).any():
        raise LayoutError(f"{path}: the map has no free cell")
    return Layout(path.stem, grid, np.zeros((0, 2), dtype=np.int64))


GENERATED_PREFIX = "generated:"


def load_layout(spec: str, *, resolution: float = 1.0) -> Layout:
    """Loads a layout by packaged name, generator seed or file path.

    Args:
        spec: a packaged name (see :func:`packaged_layouts`), ``"generated:<seed>"`` (the
            :func:`~acodwa_env.layouts.generator.generate_layout` map of that seed, default
            parameters, its own 0.5 m cells), or a path to an ASCII ``.txt``, a MovingAI ``.map``
            or a Nav2 ``.yaml`` map.
        resolution: cell size in metres for ASCII and MovingAI maps (generated and Nav2 maps
            carry their own).

    Returns:
        The layout.

    Raises:
        LayoutError: if the name is unknown or the file is invalid.
    """
    if not (resolution > 0 and math.isfinite(resolution)):
        raise LayoutError(f"resolution must be positive, got {resolution!r}")
    if spec.startswith(GENERATED_PREFIX):
        seed = spec[len(GENERATED_PREFIX) :]
        if not seed.isdigit():
            raise LayoutError(
                f"layout {spec!r}: the seed after {GENERATED_PREFIX!r} must be a non-negative "
                "integer, e.g. 'generated:17'"
            )
        return generate_layout(int(seed))
    names = packaged_layouts()
    if spec in names:
        ascii_file = resources.files("acodwa_env.layouts").joinpath(f"{spec}.txt")
        if ascii_file.is_file():
            return parse_ascii(ascii_file.read_text(), name=spec, resolution=resolution)
        return read_movingai_map(packaged_file(f"{spec}.map"), resolution=resolution)
    path = Path(spec).expanduser()
    if not path.exists():
        raise LayoutError(
            f"layout {spec!r} is neither a packaged layout {names} nor an existing file"
        )
    suffix = path.suffix.lower()
    if suffix == ".map":
        return read_movingai_map(path, resolution=resolution)
    if suffix in (".yaml", ".yml"):
        return read_nav2_map(path)
    return parse_ascii(_read_text(path), name=path.stem, resolution=resolution)
