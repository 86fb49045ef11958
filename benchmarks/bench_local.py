"""Times DWA / ACO-DWA decisions and a whole ``NavigationPolicy.act`` against their floor.

Run: ``.venv/bin/python benchmarks/bench_local.py [--repeats 300] [--compile]``. The scene is the
paper layout (30 x 30 m, 1 m cells) with the robot at an aisle crossing, four other robots around
it, and a 64-ray 360° 5 m lidar simulated by
:func:`baselines.local_controllers.scan.synthetic_scan`. Default sampling (9 x 21 candidates,
2 s at 0.1 s). In one run, the calls taken in turn so that they share the machine's load:

- the decisions (scan processing included) with the candidate kernel (``scoring="kernel"``, the
  default) and with the reference (``scoring="reference"``: the numpy critics and objective on
  the rollout kernel, the implementation before the candidate kernel);
- ``NavigationPolicy.act`` of ``aco_dwa`` (its own lidar processing, tracking, path look-ahead
  and speed cap), both ways;
- the floor: :func:`floor_kernel`, a minimal numba kernel doing the same arcs, field reads and
  dynamic-point distances for every candidate and sample, and nothing else.

Medians of single calls of wall time (``perf_counter``) and CPU time (``process_time``), each
call warmed up 5 times first (compilation or the cache load, the first decisions). With
``--compile`` the kernels' compile time is measured in a fresh process with an empty cache.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import numpy as np
from numba import njit

from acodwa_env.config import LidarConfig, RobotConfig
from acodwa_env.kinematics import unicycle_step
from acodwa_env.layouts import load_layout
from acodwa_env.policy import EpisodeContext
from baselines.local_controllers import kernels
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


@njit(cache=True)
def floor_kernel(x0, y0, th0, v, w, t, offsets, radius, probes, values, ox, oy, res, pts, hl, hw):
    """The floor: the same arcs and field reads as the DWA, the minimum clearance, its argmax.

    Every candidate, every sample: the constant-(v, ω) arc, the footprint's circles and edge
    probes read bilinearly from the distance field, the exact rectangle distance to every
    dynamic point; no first contacts, critics, admissibility or skipped reads.
    """
    best, top = 0, -math.inf
    s0, c0 = math.sin(th0), math.cos(th0)
    for i in range(v.size):
        m = math.inf
        for k in range(t.size):
            th = th0 + w[i] * t[k]
            c, s = math.cos(th), math.sin(th)
            if abs(w[i]) < 1e-6:
                x = x0 + v[i] * t[k] * math.cos(th0 + 0.5 * w[i] * t[k])
                y = y0 + v[i] * t[k] * math.sin(th0 + 0.5 * w[i] * t[k])
            else:
                x = x0 + v[i] / w[i] * (s - s0)
                y = y0 - v[i] / w[i] * (c - c0)
            for o in range(offsets.size):
                q = kernels._field(values, ox, oy, res, x + offsets[o] * c, y + offsets[o] * s)
                m = min(m, q - radius)
            for p in range(probes.shape[0]):
                bx, by = probes[p, 0], probes[p, 1]
                q = kernels._field(values, ox, oy, res, x + bx * c - by * s, y + bx * s + by * c)
                m = min(m, q)
            for p in range(pts.shape[0]):
                dx, dy = pts[p, 0] - x, pts[p, 1] - y
                ax = abs(dx * c + dy * s) - hl
                ay = abs(dy * c - dx * s) - hw
                d = math.hypot(max(ax, 0.0), max(ay, 0.0)) + min(max(ax, ay), 0.0)
                m = min(m, d)
        if m > top:
            best, top = i, m
    return best


def floor_call(ctrl: DynamicWindowController, scan) -> Callable[[], object]:
    """The floor kernel on the controller's own candidates, footprint, field and scan."""
    v, w = ctrl.sample(1.0, 0.2)
    ev = ctrl._evaluator()
    fp, pts = ctrl.footprint, np.ascontiguousarray(scan.dynamic_points, dtype=np.float64)
    vals, offsets = kernels.as_float_field(ctrl.field.values), np.ascontiguousarray(fp.offsets)
    probes = np.ascontiguousarray(fp.corners)
    ox, oy, res = float(ctrl.field.origin[0]), float(ctrl.field.origin[1]), ctrl.field.resolution
    args = (*POSE, v, w, ev.t, offsets, fp.radius, probes, vals, ox, oy, float(res), pts,
            fp.half_length, fp.half_width)  # fmt: skip
    return lambda: floor_kernel(*args)


def interleaved(calls: dict[str, Callable[[], object]], repeats: int) -> dict[str, tuple]:
    """Median wall and CPU ms of each call, the calls taken in turn (the same load for all).

    Every call runs 5 times untimed first (compilation, caches, the first decisions).
    """
    for fn in calls.values():
        for _ in range(5):
            fn()
    wall: dict[str, list[float]] = {k: [] for k in calls}
    cpu: dict[str, list[float]] = {k: [] for k in calls}
    for _ in range(repeats):
        for k, fn in calls.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            cpu[k].append(time.process_time() - c0)
            wall[k].append(time.perf_counter() - t0)
    return {k: (1e3 * statistics.median(wall[k]), 1e3 * statistics.median(cpu[k])) for k in calls}


def policy_act(name: str, ctx: EpisodeContext, ranges: np.ndarray, scoring: str):
    """``make_policy(name).act`` on the scene (global planning excluded), as a call."""
    pol = make_policy(
        name, **{"local_controller.params.scoring": scoring, "weights.params.backend": scoring}
    )
    pol.reset(ctx, seed=0)
    c, s = math.cos(POSE[2]), math.sin(POSE[2])
    d = np.subtract(ctx.goal, POSE[:2])
    obs = {
        "pose": np.asarray(POSE, np.float32),
        "goal": np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]], np.float32),
        "velocity": np.array([1.0, 0.2], np.float32),
        "lidar": ranges.astype(np.float32),
    }
    return lambda: pol.act(obs)


def compile_seconds() -> tuple[float, float]:
    """Seconds to compile the DWA kernels in a fresh process (empty cache), then to load them."""
    code = (
        "import time; t = time.perf_counter(); "
        "from baselines.local_controllers import kernels; kernels.warm_up(); "
        "print(time.perf_counter() - t)"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        run = [sys.executable, "-c", code]
        out = [float(subprocess.run(run, env=env, capture_output=True, text=True,
                                    check=True).stdout) for _ in range(2)]  # fmt: skip
    return out[0], out[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=300)
    ap.add_argument("--compile", action="store_true", help="also time the kernels' compilation")
    args = ap.parse_args()
    layout = load_layout("paper_30x30")
    ctx = EpisodeContext(
        "robot_0", layout, POSE, (29.5, 29.5), RobotConfig(), LidarConfig(n_rays=64), ANGLES,
        0.1, 0.3,
    )  # fmt: skip
    field = static_distance_field(layout.grid)
    ranges = synthetic_scan(layout.grid, POSE, ANGLES, 5.0, OTHERS)
    scan = process_scan(ranges, ANGLES, POSE, 5.0, field)
    ctrls: dict[str, DynamicWindowController] = {}
    for label, adapter in (("DWA", False), ("ACO-DWA", True)):
        for scoring in ("kernel", "reference"):
            gap = GapPheromoneWeights(backend=scoring) if adapter else None
            c = DynamicWindowController(scoring=scoring, weight_adapter=gap)
            c.reset(ctx)
            ctrls[f"{label} {scoring}"] = c
    np_dwa = DynamicWindowController(backend="numpy")
    np_dwa.reset(ctx)

    def decide(ctrl: DynamicWindowController) -> Callable[[], object]:
        def call():
            sc = process_scan(ranges, ANGLES, POSE, 5.0, field)
            return ctrl.compute(POSE, (1.0, 0.2), TARGET, sc)

        return call

    calls = {k: decide(c) for k, c in ctrls.items()}
    calls["floor"] = floor_call(ctrls["DWA kernel"], scan)
    for scoring in ("kernel", "reference"):
        calls[f"act {scoring}"] = policy_act("aco_dwa", ctx, ranges, scoring)
    calls["DWA numpy backend"] = decide(np_dwa)
    res = interleaved(calls, args.repeats)
    t_py = 1e3 * min(
        timeit_once(lambda: python_dwa(ctrls["DWA kernel"], POSE, (1.0, 0.2), TARGET, scan))
        for _ in range(3)
    )
    adapter = ctrls["ACO-DWA kernel"].weight_adapter
    assert isinstance(adapter, GapPheromoneWeights)
    print(f"scene: {len(scan.dynamic_points)} dynamic points, K={adapter.k}, dense={adapter.dense}")
    print(
        f"machine: {platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}, "
        f"load average {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores), "
        f"{args.repeats} interleaved rounds"
    )
    fw, fc = res["floor"]
    print(f"floor (rollout + field reads + dynamic points, every probe): {fw:.3f} ms wall, "
          f"{fc:.3f} ms CPU")  # fmt: skip
    print("| call (9 x 21 candidates, T = 2 s) | target ms | kernel wall / CPU ms | CPU / floor | "
          "reference wall / CPU ms | CPU / floor | reference / kernel (CPU) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for label, key, target in (
        ("DWA decision", "DWA", 0.25),
        ("ACO-DWA decision", "ACO-DWA", 0.35),
        ("NavigationPolicy.act, aco_dwa (lidar)", "act", 0.5),
    ):
        (kw, kc), (rw, rc) = res[f"{key} kernel"], res[f"{key} reference"]
        print(f"| {label} | {target} | {kw:.3f} / {kc:.3f} | {kc / fc:.2f} | {rw:.3f} / {rc:.3f} "
              f"| {rc / fc:.2f} | {rc / kc:.2f}x |")  # fmt: skip
    nw, nc = res["DWA numpy backend"]
    print(f"| DWA, numpy backend | | {nw:.3f} / {nc:.3f} | {nc / fc:.1f} | | | |")
    print(f"| DWA rollout + scoring, plain Python loops (wall) | | {t_py:.1f} | {t_py / fw:.0f} "
          "(wall) | | | |")  # fmt: skip
    d = ctrls["ACO-DWA kernel"].last
    assert d is not None
    print(f"ACO-DWA chose v={d.v:.2f} w={d.w:.2f}, weights={d.weights}")
    if args.compile:
        cold, warm = compile_seconds()
        print(f"kernel compilation: {cold:.1f} s in a fresh process with an empty cache, "
              f"{warm:.2f} s loading from the cache")  # fmt: skip


def timeit_once(fn: Callable[[], object]) -> float:
    """Wall seconds of one call."""
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
