"""Times one replan of a 16-robot fleet on the paper grid against the plain-Python reference.

Usage::

    .venv/bin/python benchmarks/bench_fleet.py [--robots 16] [--sets 50] [--window 20]

Task sets: ``--sets`` random sets of distinct start and goal cells on ``paper_30x30`` (task
ages random), drawn from seeds 0.. (timing only, nothing is tuned on them). Each set is planned
by :class:`baselines.fleet.PrioritizedPlanner` twice: *cold*, by a new planner (its goal
distance tables computed in the call), and *warm*, by a planner that planned the set before
(the fleet server's case: within an episode the goals' tables persist). The plain-Python
reference (:func:`baselines.fleet.space_time_reference.plan_fleet_reference`) plans the same set
in the same run; the sets where both give the same plans are counted (all of them unless the
planner fell back to joint retries). Prints a Markdown table, the load average, and whether the
warm median meets the 50 ms target.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from acodwa_env.grid import OccupancyGrid  # noqa: E402
from acodwa_env.layouts import load_layout  # noqa: E402
from baselines.fleet import FleetTask, PrioritizedPlanner  # noqa: E402
from baselines.fleet.space_time_reference import plan_fleet_reference  # noqa: E402

TARGET_MS = 50.0


def random_tasks(grid: OccupancyGrid, n: int, seed: int) -> dict[int, FleetTask]:
    """``n`` robots on distinct free cells with distinct free goals."""
    rng = np.random.default_rng(seed)
    free = grid.free_cells()
    picks = rng.choice(len(free), size=2 * n, replace=False)
    cells = [(int(free[i][0]), int(free[i][1])) for i in picks]
    return {
        r: FleetTask(cells[r], cells[n + r], task_start=int(rng.integers(0, 50))) for r in range(n)
    }


def _ms(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return (time.perf_counter() - t0) * 1e3


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, default=16)
    p.add_argument("--sets", type=int, default=50)
    p.add_argument("--window", type=int, default=20)
    args = p.parse_args(argv)
    grid = load_layout("paper_30x30").grid
    cold, warm, ref, same, fallbacks = [], [], [], 0, 0
    for seed in range(args.sets):
        tasks = random_tasks(grid, args.robots, seed)
        planner = PrioritizedPlanner(grid, window=args.window)
        cold.append(_ms(lambda: planner.plan(tasks)))  # noqa: B023
        plans: dict = {}
        warm.append(_ms(lambda: plans.update(planner.plan(tasks))))  # noqa: B023
        fallbacks += bool(planner.fallbacks)
        out: dict = {}
        ref.append(
            _ms(lambda: out.update(plan_fleet_reference(grid, tasks, window=args.window)))  # noqa: B023
        )
        same += out == plans
    med = {k: statistics.median(v) for k, v in (("cold", cold), ("warm", warm), ("ref", ref))}
    p90 = {
        k: float(np.percentile(v, 90)) for k, v in (("cold", cold), ("warm", warm), ("ref", ref))
    }
    print(f"{args.robots} robots, paper_30x30, window {args.window}, {args.sets} task sets")
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}\n")
    print("| implementation | median ms | p90 ms | reference / it |")
    print("|---|---|---|---|")
    for key, name in (("warm", "PrioritizedPlanner, warm"), ("cold", "PrioritizedPlanner, cold")):
        print(f"| {name} | {med[key]:.1f} | {p90[key]:.1f} | {med['ref'] / med[key]:.2f} |")
    print(f"| plain-Python reference | {med['ref']:.1f} | {p90['ref']:.1f} | 1.00 |")
    print(f"\nsame plans: {same}/{args.sets} (sets with joint retries: {fallbacks})")
    ok = med["warm"] <= TARGET_MS
    print(f"target: one replan <= {TARGET_MS:g} ms (warm median): {'met' if ok else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
