"""Times DWA / ACO-DWA decisions and a whole ``NavigationPolicy.act`` in a dense scene.

Run: ``.venv/bin/python benchmarks/bench_local.py [--repeats 300]``. The scene is the paper layout
(30 x 30 m, 1 m cells) with the robot at an aisle crossing, four other robots around it, and a
64-ray 360° 5 m lidar simulated by :func:`baselines.local_controllers.scan.synthetic_scan`.
Default sampling (9 x 21 candidates, 2 s at 0.1 s). Medians of single calls (scan processing
included), single thread, of wall time (``perf_counter``) and CPU time (``process_time``: the
machine may be shared, CPU time is what the process itself spent). The numba kernels are
compiled (or loaded from the cache) before timing.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import time

import numpy as np

from acodwa_env.config import LidarConfig, RobotConfig
from acodwa_env.kinematics import unicycle_step
from acodwa_env.layouts import load_layout
from acodwa_env.policy import EpisodeContext
from baselines.local_controllers.aco_weights import GapPheromoneWeights
from baselines.local_controllers.dwa import DynamicWindowController
from baselines.local_controllers.scan import process_scan, static_distance_field, synthetic_scan
from baselines.registry import make_policy

ANGLES = np.linspace(-math.pi, math.pi, 64, endpoint=False)
POSE = (8.0, 9.0, 0.3)
OTHERS = [(9.6, 9.2, 0.3), (8.3, 10.4, 0.3), (10.5, 8.6, 0.3), (7.0, 9.8, 0.3)]
TARGET = (12.0, 9.5)


def python_dwa(ctrl: DynamicWindowController, pose, velocity, target, scan) -> tuple[float, float]:
    """The same rollout, clearance and objective as the controller, in plain Python loops."""
    lim, dt = ctrl.limits, ctrl.dt
    fp, field = ctrl.footprint, ctrl.field
    v_lo, v_hi, w_lo, w_hi = ctrl.window(*velocity)
    vs = [v_lo + (v_hi - v_lo) * i / (ctrl.n_v - 1) for i in range(ctrl.n_v)]
    ws = [w_lo + (w_hi - w_lo) * j / (ctrl.n_w - 1) for j in range(ctrl.n_w)]
    res, h, k = field.resolution, field.values.shape[0], field.values.shape[1]
    vals = field.values

    def df(x: float, y: float) -> float:
        ix, iy = math.floor((x - field.origin[0]) / res), math.floor((y - field.origin[1]) / res)
        return float(vals[iy, ix]) if 0 <= ix < k and 0 <= iy < h else 0.0

    pts = [tuple(p) for p in scan.dynamic_points]
    rows = []
    for v in vs:
        for w in ws:
            x, y, th = pose
            clear, t_hit, end = math.inf, math.inf, None
            for step in range(1, ctrl.t.size + 1):
                t = step * dt
                xx, yy, tt = (float(a) for a in unicycle_step(x, y, th, v, w, t))
                c, s = math.cos(tt), math.sin(tt)
                cl = min(df(xx + o * c, yy + o * s) for o in fp.offsets) - fp.radius
                for bx, by in fp.corners:
                    cl = min(cl, df(xx + bx * c - by * s, yy + bx * s + by * c))
                for px, py in pts:
                    dx, dy = px - xx, py - yy
                    ax = abs(dx * c + dy * s) - fp.half_length
                    ay = abs(dy * c - dx * s) - fp.half_width
                    d = math.hypot(max(ax, 0), max(ay, 0)) + min(max(ax, ay), 0)
                    cl = min(cl, d - ctrl.dynamic_inflation)
                clear = min(clear, cl)
                if cl <= 0 and t_hit == math.inf:
                    t_hit = t
                end = (xx, yy, tt)
            heading = math.pi - abs(
                math.remainder(
                    math.atan2(target[1] - end[1], target[0] - end[0]) - end[2], math.tau
                )
            )
            d_free = v * t_hit
            ok = v * dt + v * v / (2 * lim.a_brake) <= d_free
            rows.append((v, w, heading, min(max(clear, 0), ctrl.c_max), v, ok))
    adm = [r for r in rows if r[5]] or rows
    lo = [min(r[i] for r in adm) for i in (2, 3, 4)]
    hi = [max(r[i] for r in adm) for i in (2, 3, 4)]
    best = max(
        adm,
        key=lambda r: sum(
            wt * ((r[i] - lo[j]) / (hi[j] - lo[j]) if hi[j] > lo[j] else 0.0)
            for j, (i, wt) in enumerate(zip((2, 3, 4), (0.45, 0.30, 0.25), strict=True))
        ),
    )
    return best[0], best[1]


def median_ms(fn, repeats: int) -> tuple[float, float]:
    """Median wall and CPU milliseconds of ``repeats`` calls (after one warm-up call)."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(wall), 1e3 * statistics.median(cpu)


def policy_act(name: str, ctx: EpisodeContext, ranges: np.ndarray, repeats: int):
    """Median wall/CPU ms of ``make_policy(name).act`` on the scene (global planning excluded)."""
    pol = make_policy(name)
    pol.reset(ctx, seed=0)
    c, s = math.cos(POSE[2]), math.sin(POSE[2])
    d = np.subtract(ctx.goal, POSE[:2])
    obs = {
        "pose": np.asarray(POSE, np.float32),
        "goal": np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]], np.float32),
        "velocity": np.array([1.0, 0.2], np.float32),
        "lidar": ranges.astype(np.float32),
    }
    return median_ms(lambda: pol.act(obs), repeats)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=300)
    args = ap.parse_args()
    layout = load_layout("paper_30x30")
    ctx = EpisodeContext(
        "robot_0", layout, POSE, (29.5, 29.5), RobotConfig(), LidarConfig(n_rays=64), ANGLES,
        0.1, 0.3,
    )  # fmt: skip
    field = static_distance_field(layout.grid)
    ranges = synthetic_scan(layout.grid, POSE, ANGLES, 5.0, OTHERS)
    dwa = DynamicWindowController()
    dwa.reset(ctx)
    adapter = GapPheromoneWeights()
    aco = DynamicWindowController(weight_adapter=adapter)
    aco.reset(ctx)

    def decide(ctrl: DynamicWindowController):
        scan = process_scan(ranges, ANGLES, POSE, 5.0, field)
        return ctrl.compute(POSE, (1.0, 0.2), TARGET, scan)

    np_dwa = DynamicWindowController(backend="numpy")
    np_dwa.reset(ctx)
    np_aco = DynamicWindowController(backend="numpy", weight_adapter=GapPheromoneWeights())
    np_aco.reset(ctx)
    scan = process_scan(ranges, ANGLES, POSE, 5.0, field)
    rows = [
        ("DWA, numba kernel (default)", median_ms(lambda: decide(dwa), args.repeats)),
        ("ACO-DWA (DWA + gap weights), numba", median_ms(lambda: decide(aco), args.repeats)),
        ("DWA, numpy reference", median_ms(lambda: decide(np_dwa), args.repeats)),
        ("ACO-DWA, numpy reference", median_ms(lambda: decide(np_aco), args.repeats)),
    ]  # fmt: skip
    for name in ("aco_dwa", "astar_dwa"):
        rows.append(
            (f"NavigationPolicy.act, {name} (lidar)", policy_act(name, ctx, ranges, args.repeats))
        )
    t_py = median_ms(lambda: python_dwa(dwa, POSE, (1.0, 0.2), TARGET, scan), 3)
    rows.append(("DWA rollout + scoring, plain Python loops", t_py))
    d = decide(aco)
    print(f"scene: {len(scan.dynamic_points)} dynamic points, K={adapter.k}, dense={adapter.dense}")
    print(
        f"machine: {platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}, "
        f"load average {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)"
    )
    print("| call (9 x 21 candidates, T = 2 s) | median wall ms | median CPU ms |")
    print("|---|---|---|")
    for label, (w, c) in rows:
        print(f"| {label} | {w:.3f} | {c:.3f} |")
    print(f"| ratio plain Python / numba DWA | {t_py[0] / rows[0][1][0]:.0f}x | "
          f"{t_py[1] / max(rows[0][1][1], 1e-9):.0f}x |")  # fmt: skip
    print(f"ACO-DWA chose v={d.v:.2f} w={d.w:.2f}, weights={d.weights}")


if __name__ == "__main__":
    main()
