"""Times A*, ACO and GA on the paper grid and reports their convergence over seeds.

Usage::

    .venv/bin/python benchmarks/bench_global_planners.py [--repeats 5] [--seeds 20]

Task: ``paper_30x30``, corner (0, 0) to (29, 29). ACO and GA run the paper's 800 iterations with
50 ants / individuals. The plain-Python references run fewer iterations and are scaled linearly
to 800 (ACO: :func:`baselines.global_planners.aco.aco_reference`; GA: the same kernel code
interpreted, in a subprocess with ``NUMBA_DISABLE_JIT=1``). Prints Markdown tables.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from acodwa_env.grid import OccupancyGrid  # noqa: E402
from acodwa_env.layouts import load_layout  # noqa: E402
from baselines.global_planners import (  # noqa: E402
    AntColonyPlanner,
    AStarPlanner,
    GeneticPlanner,
)

START, GOAL, K = (0, 0), (29, 29), 800

GA_REFERENCE = """
import json, sys, time, numpy as np
sys.path.insert(0, {root!r})
from acodwa_env.layouts import load_layout
from baselines.global_planners.ga import GeneticPlanner
g = load_layout("paper_30x30").grid
with np.errstate(over="ignore"):
    t = time.perf_counter()
    GeneticPlanner(n_generations={n}).plan(g, {s}, {t}, np.random.default_rng(0))
print(json.dumps(time.perf_counter() - t))
"""


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def quartiles(values: list[float]) -> str:
    q1, q2, q3 = np.percentile(values, [25, 50, 75])
    return f"{q2:.0f} [{q1:.0f}, {q3:.0f}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--ref-iterations", type=int, default=10)
    args = ap.parse_args()
    grid = load_layout("paper_30x30").grid
    rng = np.random.default_rng
    # warm up (numba compilation or cache load)
    AntColonyPlanner(n_iterations=2).plan(grid, START, GOAL, rng(0))
    GeneticPlanner(n_generations=2).plan(grid, START, GOAL, rng(0))

    def astar_cold() -> None:
        OccupancyGrid(grid.occupied).astar(START, GOAL)

    rows = [
        ("A* (cold grid: adjacency built)", median_time(astar_cold, args.repeats * 4), None),
        ("A* (warm grid)", median_time(lambda: grid.astar(START, GOAL), args.repeats * 4), None),
    ]
    aco = median_time(lambda: AntColonyPlanner().plan(grid, START, GOAL, rng(1)), args.repeats)
    n_ref = args.ref_iterations
    ref_planner = AntColonyPlanner(n_iterations=n_ref, backend="python")
    aco_ref = median_time(lambda: ref_planner.plan(grid, START, GOAL, rng(1)), 1) * K / n_ref
    rows += [("ACO 50 ants x 800 (numba)", aco, None), ("ACO reference (Python)", aco_ref, aco)]
    sc = median_time(
        lambda: AntColonyPlanner(shortcut=True).plan(grid, START, GOAL, rng(1)), args.repeats
    )
    sc_planner = AntColonyPlanner(n_iterations=n_ref, backend="python", shortcut=True)
    sc_ref = median_time(lambda: sc_planner.plan(grid, START, GOAL, rng(1)), 1) * K / n_ref
    rows += [
        ("ACO + shortcut, shipped configs (numba)", sc, None),
        ("ACO + shortcut reference (Python)", sc_ref, sc),
    ]
    ga = median_time(lambda: GeneticPlanner().plan(grid, START, GOAL, rng(1)), args.repeats)
    code = GA_REFERENCE.format(root=str(ROOT), n=n_ref * 2, s=START, t=GOAL)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(out.stderr)
    ga_ref = json.loads(out.stdout.strip().splitlines()[-1]) * K / (n_ref * 2)
    rows += [("GA 50 x 800 (numba)", ga, None), ("GA same code, NUMBA_DISABLE_JIT=1", ga_ref, ga)]

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}; task paper_30x30 {START}->{GOAL}\n")  # fmt: skip
    print("| planner | median wall time | speed-up of the compiled version |")
    print("|---|---|---|")
    for name, t, fast in rows:
        shown = f"{t * 1e3:.2f} ms" if t < 1 else f"{t:.2f} s"
        ratio = f"{t / fast:.0f}x" if fast else ""
        print(f"| {name} | {shown} | {ratio} |")

    a_len = AStarPlanner().plan(grid, START, GOAL).length
    print(f"\nConvergence over {args.seeds} seeds (A* length {a_len:.2f} m); median [IQR]:\n")
    print("| planner | k_conv | stagnation (W=50) | length / A* | turns | wall time |")
    print("|---|---|---|---|---|---|")
    planners = (
        ("ACO", AntColonyPlanner()),
        ("ACO + shortcut (shipped)", AntColonyPlanner(shortcut=True)),
        ("GA", GeneticPlanner()),
    )
    for name, planner in planners:
        res = [planner.plan(grid, START, GOAL, rng(seed)) for seed in range(args.seeds)]
        kc = [r.info["convergence_iteration"] for r in res]
        st = [r.info["stagnation_iteration"] or K for r in res]
        ratio = [r.length / a_len for r in res]
        turns = [r.info["turns"] for r in res]
        r1, r2, r3 = np.percentile(ratio, [25, 50, 75])
        wall = statistics.median(r.wall_time for r in res)
        print(
            f"| {name} | {quartiles(kc)} | {quartiles(st)} | {r2:.3f} [{r1:.3f}, {r3:.3f}] "
            f"| {quartiles(turns)} | {wall:.2f} s |"
        )


if __name__ == "__main__":
    main()
