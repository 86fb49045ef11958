"""Agent-steps/s of the vector env against a bare pymunk floor and VMAS, in the same run.

Three measurements per robot count, interleaved repetition by repetition so that load changes hit
all of them alike:

- ``vector``: ``acodwa_env.vector_env(num_envs=K)`` on the paper site (32-ray lidar, the default
  substeps, no workers), random actions from a pre-generated pool, lean infos;
- ``floor``: the same site's shelves and walls and the same robots (``DiffDriveRobot``: body,
  control body, joints) in one bare ``pymunk.Space`` at the same substeps, each control step only
  driving every robot with a random command and stepping the space (no lidar, no contacts,
  no observations, no rewards);
- ``vmas`` (with ``--peers-python``): VMAS navigation batched over ``--vmas-envs`` (64)
  environments in the peers' venv (``benchmarks/peers/bench_peers.py --env vmas``).

All figures are agent-steps/s (robot x control step); the floor and VMAS ratios are what the
targets in ``docs/performance.md`` are stated in.

Usage::

    python benchmarks/bench_vector_env.py [--robots 4 16] [--copies 16] [--reps 7]
        [--peers-python PEERS/bin/python] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pymunk

import acodwa_env
from acodwa_env.sim.layout import shelf_boxes, wall_boxes
from acodwa_env.sim.robot import DiffDriveRobot

POOL = 64
PEER_SCRIPT = Path(__file__).resolve().parent / "peers" / "bench_peers.py"


def vector_stepper(n: int, copies: int) -> tuple[Callable[[int], None], int]:
    """One step of the vector env (K copies x n robots), and its slot count."""
    env = acodwa_env.vector_env(
        num_envs=copies, n_robots=n, max_cycles=1_000_000, obstacles={"n_workers": 0}
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, (env.num_envs, 2)) for _ in range(POOL)]

    def step(i: int) -> None:
        env.step(pool[i % POOL])

    return step, env.num_envs


def floor_stepper(n: int) -> tuple[Callable[[int], None], int]:
    """One control step of the bare pymunk floor with n robots, and n."""
    env = acodwa_env.parallel_env(n_robots=n, obstacles={"n_workers": 0})
    env.reset(seed=0)
    assert env.world is not None
    starts = env.world.poses()
    cfg = env.config
    space = pymunk.Space()
    space.iterations = 20
    space.collision_slop = cfg.physics.collision_slop
    space.damping = 1.0
    grid = env.layout.grid
    for x0, y0, x1, y1 in [*shelf_boxes(grid), *wall_boxes(grid)]:
        poly = pymunk.Poly(space.static_body, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
        poly.friction = 0.5
        space.add(poly)
    robots = [DiffDriveRobot(space, i, tuple(p), cfg.robot) for i, p in enumerate(starts)]
    lim = cfg.robot.limits
    rng = np.random.default_rng(0)
    pool = [
        np.column_stack(
            [rng.uniform(lim.v_min, lim.v_max, n), rng.uniform(-lim.w_max, lim.w_max, n)]
        ).tolist()
        for _ in range(POOL)
    ]
    dt, substeps = cfg.physics.dt, cfg.physics.substeps
    sub_dt = dt / substeps

    def step(i: int) -> None:
        for r, (v, w) in zip(robots, pool[i % POOL], strict=True):
            r.v_cmd = v
            r.w_cmd = w
            r.drive(dt)
        for _ in range(substeps):
            space.step(sub_dt)

    return step, n


def calibrate(step: Callable[[int], None], target_s: float) -> int:
    """Steps that take about ``target_s`` seconds (after 10 warm-up steps)."""
    for i in range(10):
        step(i)
    t0 = time.perf_counter()
    for i in range(20):
        step(i)
    per = (time.perf_counter() - t0) / 20
    return int(min(max(target_s / max(per, 1e-9), 20), 50_000))


def vmas_agent_steps(python: str, n: int, num_envs: int, reps: int) -> float | None:
    """VMAS navigation agent-steps/s (env-steps/s x n), batched over ``num_envs``."""
    cmd = [python, str(PEER_SCRIPT), "--env", "vmas", "--n", str(n), "--num-envs",
           str(num_envs), "--reps", str(reps)]  # fmt: skip
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=900, check=True).stdout
    except (subprocess.SubprocessError, OSError) as exc:
        print(f"vmas N={n} failed: {exc}", file=sys.stderr)
        return None
    rec = json.loads(out.strip().splitlines()[-1])
    return float(rec["throughput_per_s_median"]) * n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", type=int, nargs="+", default=[4, 16])
    ap.add_argument("--copies", type=int, default=16, help="warehouse copies of the vector env")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--target-s", type=float, default=1.0)
    ap.add_argument("--peers-python", default=None, help="python of the peers venv (VMAS)")
    ap.add_argument("--vmas-envs", type=int, default=64)
    ap.add_argument("--json", default=None, help="write the records here")
    args = ap.parse_args()
    rows = []
    for n in args.robots:
        runs = {"vector": vector_stepper(n, args.copies), "floor": floor_stepper(n)}
        sizes = {k: calibrate(step, args.target_s) for k, (step, _) in runs.items()}
        per: dict[str, list[float]] = {k: [] for k in runs}
        for _ in range(args.reps):  # interleaved: vector, floor, vector, floor, ...
            for k, (step, slots) in runs.items():
                t0 = time.perf_counter()
                for i in range(sizes[k]):
                    step(i)
                per[k].append(sizes[k] * slots / (time.perf_counter() - t0))
        vmas = None
        if args.peers_python:
            vmas = vmas_agent_steps(args.peers_python, n, args.vmas_envs, args.reps)
        rec = {
            "robots": n,
            "copies": args.copies,
            "vector_agent_steps_per_s": statistics.median(per["vector"]),
            "floor_agent_steps_per_s": statistics.median(per["floor"]),
            "vmas_agent_steps_per_s": vmas,
            "load_average_1min": os.getloadavg()[0],
        }
        rec["floor_over_vector"] = rec["floor_agent_steps_per_s"] / rec["vector_agent_steps_per_s"]
        if vmas:
            rec["vector_over_vmas"] = rec["vector_agent_steps_per_s"] / vmas
        rows.append(rec)
        print(json.dumps(rec), flush=True)
    head = "| robots | vector env agent-steps/s | pymunk floor | floor / vector | VMAS x64 |"
    print(f"\n{head} ours / VMAS |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        v = r["vmas_agent_steps_per_s"]
        print(
            f"| {r['robots']} | {r['vector_agent_steps_per_s']:,.0f} | "
            f"{r['floor_agent_steps_per_s']:,.0f} | {r['floor_over_vector']:.2f}x | "
            + ("- | - |" if v is None else f"{v:,.0f} | {r['vector_over_vmas']:.2f}x |")
        )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
