"""Layout writers: ASCII maps (with stations) and MovingAI ``.map`` files.

Both formats store cells only; the cell size is not in the file, so a saved map loads back with
``load_layout(path, resolution=layout.grid.resolution)``. MovingAI maps have no station cell
(``S`` means swamp there): stations are written as free floor.
"""

from __future__ import annotations

from pathlib import Path

from acodwa_env.errors import LayoutError
from acodwa_env.layouts.layout import STATION_CHAR, Layout


def layout_rows(layout: Layout, *, blocked: str = "#", station: str = STATION_CHAR) -> list[str]:
    """The map as text rows, first row = top row (the ASCII convention).

    Args:
        layout: the layout.
        blocked: character of occupied cells.
        station: character of station cells (``"."`` to drop them).

    Returns:
        One string a row.
    """
    occ = layout.grid.occupied
    chars = [[blocked if c else "." for c in row] for row in occ]
    for ix, iy in layout.stations:
        chars[int(iy)][int(ix)] = station
    return ["".join(row) for row in reversed(chars)]


def save_layout(layout: Layout, path: str | Path) -> Path:
    """Writes ``layout`` as ASCII (``.txt``, stations ``S``) or MovingAI (``.map``).

    Args:
        layout: the layout.
        path: the file; its suffix picks the format.

    Returns:
        The path written.

    Raises:
        LayoutError: for another suffix or an unwritable path.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".txt":
        text = "\n".join(layout_rows(layout)) + "\n"
    elif suffix == ".map":
        g = layout.grid
        header = ["type octile", f"height {g.height}", f"width {g.width}", "map"]
        text = "\n".join(header + layout_rows(layout, blocked="@", station=".")) + "\n"
    else:
        raise LayoutError(f"{path}: unknown map format {suffix!r}; use .txt (ASCII) or .map")
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise LayoutError(f"{path}: cannot be written ({exc.strerror or exc})") from None
    return path
