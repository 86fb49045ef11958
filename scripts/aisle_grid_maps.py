"""Writes the 1 m-aisle tuning maps of ``configs/maps/aisles_1m/`` (MovingAI format, 1 m cells).

Each map is a grid of rectangular shelf blocks separated by one-cell (1 m) aisles, with an open
area on the left and right and a one-cell perimeter aisle: the aisle width of the MovingAI
``warehouse-*-1`` maps, but other block sizes and counts. They are tuning material for the
trackers and the DWA stacks at the corners of 1 m aisles (docs/planners_local.md, "Trackers at
the corners of 1 m aisles"); the evaluation uses other maps (docs/evaluation.md).

    python scripts/aisle_grid_maps.py            # rewrites the four maps
"""

from __future__ import annotations

import argparse
from pathlib import Path

#: (name, block width, block height, blocks across, blocks down, open left, open right), cells.
MAPS = [
    ("aisles1m_a", 6, 2, 5, 7, 8, 6),
    ("aisles1m_b", 8, 1, 4, 9, 6, 8),
    ("aisles1m_c", 12, 2, 3, 6, 10, 4),
    ("aisles1m_d", 5, 3, 6, 5, 7, 7),
]


def aisle_grid(bw: int, bh: int, nx: int, ny: int, open_l: int, open_r: int) -> list[str]:
    """The rows of one map (first row = top), ``T`` shelf or wall, ``.`` free."""
    w = open_l + nx * (bw + 1) + open_r + 2
    h = ny * (bh + 1) + 3
    rows = [
        ["T" if x in (0, w - 1) or y in (0, h - 1) else "." for x in range(w)] for y in range(h)
    ]
    for j in range(ny):
        y0 = 2 + j * (bh + 1)
        for i in range(nx):
            x0 = 1 + open_l + i * (bw + 1)
            for y in range(y0, y0 + bh):
                rows[y][x0 : x0 + bw] = ["T"] * bw
    return ["".join(r) for r in rows]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="configs/maps/aisles_1m", help="output folder")
    out = Path(ap.parse_args(argv).out)
    out.mkdir(parents=True, exist_ok=True)
    for name, *dims in MAPS:
        rows = aisle_grid(*dims)
        text = f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n" + "\n".join(rows)
        (out / f"{name}.map").write_text(text + "\n")
        print(f"{out / name}.map: {len(rows[0])} x {len(rows)} cells")


if __name__ == "__main__":
    main()
