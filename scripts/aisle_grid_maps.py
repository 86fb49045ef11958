"""Writes the aisle-grid tuning maps of ``configs/maps/aisles_1m/`` and ``aisles_2m/``.

Each map (MovingAI format, 1 m cells) is a grid of rectangular shelf blocks separated by aisles
of one or two cells (1 m or 2 m), with an open area at each end and a perimeter aisle: the aisle
widths of the MovingAI ``warehouse-10-20-10-2-1`` and ``-2-2`` maps (evaluation maps), with other
block sizes and counts. They are tuning material for the trackers and the DWA stacks in narrow
aisles (docs/planners_local.md, "Trackers at the corners of 1 m aisles"; docs/evaluation.md,
"Layout seeds").

    python scripts/aisle_grid_maps.py            # rewrites the seven maps
"""

from __future__ import annotations

import argparse
from pathlib import Path

#: (name, block width, block height, blocks across, blocks down, open left, open right, aisle),
#: cells.
MAPS = [
    ("aisles1m_a", 6, 2, 5, 7, 8, 6, 1),
    ("aisles1m_b", 8, 1, 4, 9, 6, 8, 1),
    ("aisles1m_c", 12, 2, 3, 6, 10, 4, 1),
    ("aisles1m_d", 5, 3, 6, 5, 7, 7, 1),
    ("aisles2m_a", 10, 2, 6, 8, 14, 12, 2),
    ("aisles2m_b", 8, 3, 7, 6, 12, 14, 2),
    ("aisles2m_c", 12, 2, 5, 9, 17, 8, 2),
]


def aisle_grid(
    bw: int, bh: int, nx: int, ny: int, open_l: int, open_r: int, aisle: int = 1
) -> list[str]:
    """The rows of one map (first row = top), ``T`` shelf or wall, ``.`` free.

    The blocks start ``open_l`` cells after the west wall and are ``aisle`` cells apart; after
    the last block come ``aisle + open_r`` free columns, and a perimeter aisle of ``aisle``
    rows runs along the north and south walls.
    """
    w = 1 + open_l + nx * (bw + aisle) + open_r + 1
    h = 1 + aisle + ny * (bh + aisle) + 1
    wall = {0, w - 1}
    rows = [["T" if x in wall or y in (0, h - 1) else "." for x in range(w)] for y in range(h)]
    for j in range(ny):
        y0 = 1 + aisle + j * (bh + aisle)
        for i in range(nx):
            x0 = 1 + open_l + i * (bw + aisle)
            for y in range(y0, y0 + bh):
                rows[y][x0 : x0 + bw] = ["T"] * bw
    return ["".join(r) for r in rows]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="configs/maps", help="folder of the aisles_<k>m folders")
    root = Path(ap.parse_args(argv).out)
    for name, bw, bh, nx, ny, open_l, open_r, aisle in MAPS:
        rows = aisle_grid(bw, bh, nx, ny, open_l, open_r, aisle)
        folder = root / f"aisles_{aisle}m"
        folder.mkdir(parents=True, exist_ok=True)
        text = f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n" + "\n".join(rows)
        (folder / f"{name}.map").write_text(text + "\n")
        print(f"{folder / name}.map: {len(rows[0])} x {len(rows)} cells")


if __name__ == "__main__":
    main()
