"""How deep a robot sinks into a thin body, against the motion per physics substep.

The measurement behind ``acodwa_env.config.MAX_SUBSTEP_RATIO`` (see ``docs/reliability.md``):
a robot drives at full speed into a one-cell shelf column, or head-on into a second robot, with
``dt`` chosen so that ``v_max * dt / substeps`` is a given multiple (the ratio) of the thinnest
half-size of the bodies involved. Each case reports the deepest overlap (as a fraction of that
half-size) and whether the robot ended up beyond the column or beyond the other robot (tunnelled).

Run::

    .venv/bin/python scripts/substep_limit.py > substep_limit.json
    .venv/bin/python scripts/substep_limit.py --masses    # why robot.mass >= 1 kg

It prints one JSON report (a list of cases) and a summary line per ratio on stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

import acodwa_env
import acodwa_env.config
from acodwa_env.errors import ConfigError

RATIOS = (0.1, 0.25, 0.4, 0.5, 0.6, 0.75, 1.0, 1.5, 2.0, 3.0)
# (robot side m, cell size m, substeps): thin robot, thin shelf, both at the default size
CASES = ((0.1, 1.0, 4), (0.5, 0.1, 4), (0.5, 1.0, 2), (0.05, 1.0, 8))


def _column_map(path: Path, cells_x: int, rows: int) -> Path:
    """A map of ``rows`` rows with a one-cell shelf column in the middle."""
    mid = cells_x // 2
    row = "".join("#" if ix == mid else "." for ix in range(cells_x))
    path.write_text("\n".join([row] * rows) + "\n")
    return path


def _run_case(kind: str, side: float, cell: float, substeps: int, ratio: float, tmp: Path) -> Any:
    v_max = 2.0
    half = min(side / 2, cell / 2)
    dt = ratio * half * substeps / v_max
    cells_x = math.ceil(12.0 / cell)
    rows = max(3, math.ceil((side + 0.5) / cell))
    mid = cells_x // 2
    layout = _column_map(tmp / f"col_{cells_x}_{rows}.txt", cells_x, rows)
    y = 0.5 * rows * cell
    face = mid * cell  # left face of the column
    if kind == "shelf":
        starts = [(face - 2.5, y, 0.0)]
        goals = [(face - 2.5 - 0.3, y)]
    else:  # two robots head-on, both left of the column
        starts = [(face - 4.0, y, 0.0), (face - 4.0 + 2.0 + side, y, math.pi)]
        goals = [(face - 4.0 - 0.3, y), (face - 4.0 + 2.3 + side, y)]
    n = len(starts)
    conf = {
        "layout": str(layout), "cell_size": cell, "n_robots": n, "max_cycles": 10_000,
        "robot": {"length": side, "width": side, "v_max": v_max, "a_lin": 20.0, "a_brake": 20.0},
        "physics": {"dt": dt, "substeps": substeps},
        "tasks": {"starts": starts, "goals": goals, "goal_tolerance": 0.01},
    }  # fmt: skip
    env = acodwa_env.parallel_env(conf)
    env.reset(seed=0)
    world = env.unwrapped.world
    deepest = 0.0
    t_end = 3.0 / v_max + 1.0
    for _ in range(math.ceil(t_end / dt)):
        if not env.agents:
            break
        env.step(dict.fromkeys(env.agents, np.array([1.0, 0.0])))
        for r in world.robots:
            for hit in world.space.shape_query(r.shape):
                if hit.shape is not None:
                    pts = hit.contact_point_set.points
                    deepest = max(deepest, max((-p.distance for p in pts), default=0.0))
    poses = world.poses()
    if kind == "shelf":
        through = bool(poses[0, 0] > face + 0.5 * cell)
    else:
        through = bool(poses[0, 0] > poses[1, 0])
    return {
        "kind": kind, "robot_side": side, "cell_size": cell, "substeps": substeps,
        "dt": round(dt, 5), "ratio": ratio, "half_size": half,
        "deepest_overlap": round(deepest, 4), "overlap_per_half_size": round(deepest / half, 3),
        "tunnelled": through,
    }  # fmt: skip


def mass_probe(masses: tuple[float, ...] = (1e-300, 1e-12, 1e-3, 1.0, 100.0, 1e4)) -> list:
    """Pose after 2 s of (v_max, w_max / 5) in free space for robots of each mass.

    The mass is set on the body directly (the config refuses masses below 1 kg).
    """
    import pymunk

    out = []
    for m in masses:
        env = acodwa_env.parallel_env(
            layout="open_10x10", n_robots=1,
            tasks={"starts": [[2.5, 5.5, 0.0]], "goals": [[8.5, 8.5]]},
        )  # fmt: skip
        env.reset(seed=0)
        body = env.unwrapped.world.robots[0].body
        body.mass, body.moment = m, pymunk.moment_for_box(m, (0.7, 0.5))
        for _ in range(20):
            env.step({"robot_0": np.array([1.0, 0.2])})
        out.append({"mass": m, "pose": env.unwrapped.world.poses()[0].round(4).tolist()})
    return out


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--work", default="/tmp/substep_limit", help="folder for the test maps")
    p.add_argument("--masses", action="store_true", help="only the robot-mass probe")
    args = p.parse_args(argv)
    if args.masses:
        print(json.dumps(mass_probe(), indent=1))
        return 0
    acodwa_env.config.MAX_SUBSTEP_RATIO = math.inf  # measure beyond the validated limit
    tmp = Path(args.work)
    tmp.mkdir(parents=True, exist_ok=True)
    out = []
    for ratio in RATIOS:
        rows = []
        for kind in ("shelf", "robot"):
            for side, cell, sub in CASES:
                if kind == "robot" and cell < side:
                    continue  # robots meet in free space: the cell size does not matter
                try:
                    rows.append(_run_case(kind, side, cell, sub, ratio, tmp))
                except ConfigError as exc:  # dt above its 1 s bound
                    print(f"skip ratio {ratio} side {side} cell {cell}: {exc}", file=sys.stderr)
        out += rows
        worst = max(r["overlap_per_half_size"] for r in rows)
        through = sum(r["tunnelled"] for r in rows)
        print(f"ratio {ratio}: worst overlap {worst:.2f} half-sizes, {through} of "
              f"{len(rows)} tunnelled", file=sys.stderr)  # fmt: skip
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
