"""Benchmark of the visual obstacle positioning pipeline on the paper's 30x30 layout.

Generates frames with 1-3 unoccluded obstacles (robot, worker, cart) up to 8 m away under
three condition levels (nominal, hard, extreme: lighting gain, response gamma, uneven light,
cast shadows, sensor noise, blur), runs the whole pipeline on each and prints Markdown tables:
recall, precision, median position error within 5 m, classification accuracy, time per frame
(median per-frame ``time.process_time()`` CPU time and wall time, with the expected view cached
and with it rendered).

Usage::

    .venv/bin/python benchmarks/bench_perception.py [--frames 150] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from acodwa_env.layouts import load_layout, parse_ascii
from acodwa_env.perception import CLASSES, LightingConfig, Perception, make_object
from acodwa_env.perception.render import Renderer

LEVELS = {
    # name: (gain range, response gamma range, gradient max, shadow strength max, noise, blur)
    "nominal": ((0.7, 1.3), (0.9, 1.1), 0.0, 0.5, 3.0, 0.6),
    "hard": ((0.45, 1.8), (0.75, 1.35), 0.25, 0.6, 7.0, 1.0),
    "extreme": ((0.3, 2.4), (0.6, 1.6), 0.4, 0.7, 14.0, 1.5),
}
MATCH_RADIUS = 0.75  # m: a detection within this distance of a true centre is a hit


def sample_frame(perc: Perception, open_view: Renderer, rng: np.random.Generator, max_tries=50):
    """A robot pose and 1-3 objects in view, on free floor, unoccluded, base visible.

    ``open_view`` renders the same camera without shelves: an object is unoccluded when the
    full scene shows at least 97 % of the pixels it covers on its own in the open.
    """
    grid = perc.renderer.layout.grid
    free = grid.free_cells()
    cam = perc.camera
    d_min = cam.nearest_visible_floor() + 0.6
    half = 0.5 * perc.camera_config.hfov - 0.12
    for _ in range(max_tries):
        c = free[rng.integers(len(free))]
        pose = (*grid.cell_to_world(tuple(c)), float(rng.uniform(-math.pi, math.pi)))
        n = int(rng.integers(1, 4))
        objs: list[tuple] = []
        for _ in range(n * 6):
            if len(objs) == n:
                break
            r = float(rng.uniform(d_min, 8.0))
            b = float(rng.uniform(-half, half))
            x = pose[0] + r * math.cos(pose[2] + b)
            y = pose[1] + r * math.sin(pose[2] + b)
            cls = CLASSES[int(rng.integers(len(CLASSES)))]
            o = make_object(cls, x, y, float(rng.uniform(-math.pi, math.pi)))
            rad = 0.5 * math.hypot(o[3], o[4])
            if not _clear(grid, x, y, rad + 0.05):
                continue
            if any(math.hypot(x - p[0], y - p[1]) < rad + 0.7 for p in objs):
                continue
            objs.append(o)
        if len(objs) != n:
            continue
        full = perc.renderer.render(pose, objs, with_expected=False).object_mask
        ok = True
        for i, o in enumerate(objs):
            alone = open_view.render(pose, [o], with_expected=False).object_mask == 0
            seen = full == i
            rows, cols = np.nonzero(alone)
            h, w = alone.shape
            if rows.size == 0 or seen.sum() < 0.97 * alone.sum():
                ok = False  # out of view or occluded (by a shelf or another object)
            elif rows.max() >= h - 1 or cols.min() <= 0 or cols.max() >= w - 1:
                ok = False  # base or side cut by the image border
        if ok:
            return pose, objs
    return None


def _clear(grid, x: float, y: float, rad: float) -> bool:
    for dx in (-rad, 0.0, rad):
        for dy in (-rad, 0.0, rad):
            if not grid.is_free(grid.world_to_cell(x + dx, y + dy)):
                return False
    return True


def sample_lighting(level: str, rng: np.random.Generator) -> LightingConfig:
    gain, gam, grad, shadow, _, _ = LEVELS[level]
    return LightingConfig(
        gain=float(rng.uniform(*gain)),
        response_gamma=float(rng.uniform(*gam)),
        gradient=float(rng.uniform(0.0, grad)),
        gradient_angle=float(rng.uniform(-math.pi, math.pi)),
        shadows=True,
        shadow_strength=float(rng.uniform(0.2, shadow)),
        light_elevation=float(rng.uniform(0.6, 1.3)),
        light_azimuth=float(rng.uniform(-math.pi, math.pi)),
    )


def run_level(level: str, n_frames: int, seed: int) -> dict[str, float]:
    _, _, _, _, noise, blur = LEVELS[level]
    layout = load_layout("paper_30x30")
    perc = Perception(layout, {"noise_std": noise, "blur_sigma": blur})
    w, h = layout.grid.width, layout.grid.height
    free = parse_ascii("\n".join(["." * w] * h), name="open", resolution=layout.grid.resolution)
    open_view = Renderer(free, perc.camera_config, walls=False)
    rng = np.random.default_rng(seed)
    n_true = n_det = n_hit = n_cls = 0
    errs: list[float] = []
    times: list[float] = []
    times_total: list[float] = []
    cpu: list[float] = []
    cpu_total: list[float] = []
    for _ in range(n_frames):
        sample = sample_frame(perc, open_view, rng)
        if sample is None:
            continue
        pose, objs = sample
        fr = perc.render(pose, objs, rng, sample_lighting(level, rng))
        perc.clear_cache()  # time the expected-view render too (as for a new pose)
        t0, c0 = time.perf_counter(), time.process_time()
        dets, _ = perc.detect_stages(fr.image, pose)
        t1, c1 = time.perf_counter(), time.process_time()
        perc.detect_stages(fr.image, pose)  # same pose again: expected view cached
        t2, c2 = time.perf_counter(), time.process_time()
        times_total.append(1e3 * (t1 - t0))
        times.append(1e3 * (t2 - t1))
        cpu_total.append(1e3 * (c1 - c0))
        cpu.append(1e3 * (c2 - c1))
        n_true += len(objs)
        n_det += len(dets)
        used: set[int] = set()
        for o in objs:
            dist = [
                math.hypot(d.x - o[0], d.y - o[1]) if j not in used else math.inf
                for j, d in enumerate(dets)
            ]
            if not dist or min(dist) > MATCH_RADIUS:
                continue
            j = int(np.argmin(dist))
            used.add(j)
            n_hit += 1
            n_cls += dets[j].class_name == CLASSES[int(o[6])]
            if math.hypot(o[0] - pose[0], o[1] - pose[1]) <= 5.0:
                errs.append(dist[j])
    return {
        "frames": n_frames,
        "objects": n_true,
        "recall": n_hit / max(n_true, 1),
        "precision": n_hit / max(n_det, 1),
        "median_err_5m": statistics.median(errs) if errs else math.nan,
        "accuracy": n_cls / max(n_hit, 1),
        "ms_pipeline": statistics.median(times),
        "ms_with_render": statistics.median(times_total),
        "cpu_pipeline": statistics.median(cpu),
        "cpu_with_render": statistics.median(cpu_total),
    }


def save_figures(out_dir: str, seed: int = 3) -> None:
    """Writes a rendered frame and each stage's output as docs/img/perception_*.png."""
    import cv2

    from acodwa_env.perception.pipeline import equalize

    layout = load_layout("paper_30x30")
    perc = Perception(layout, {"noise_std": 4.0, "blur_sigma": 0.8})
    rng = np.random.default_rng(seed)
    pose = (1.5, 25.0, 0.0)
    objs = [
        make_object("robot", 3.8, 24.2, 0.4),
        make_object("worker", 6.0, 25.5, 0.0),
        make_object("cart", 8.5, 24.6, 1.2),
    ]
    light = LightingConfig(
        gain=1.3, response_gamma=1.15, gradient=0.15, gradient_angle=0.8,
        shadow_strength=0.5, light_elevation=0.8, light_azimuth=2.5,
    )  # fmt: skip
    fr = perc.render(pose, objs, rng, light)
    dets, seg = perc.detect_stages(fr.image, pose)
    overlay = cv2.cvtColor(seg.denoised, cv2.COLOR_GRAY2BGR)
    for b in seg.blobs:
        cv2.drawContours(overlay, [b.contour.reshape(-1, 1, 2)], -1, (0, 200, 255), 1)
    for d in dets:
        u, v, w, h = d.bbox
        cv2.rectangle(overlay, (u, v), (u + w, v + h), (0, 255, 0), 1)
        label = f"{d.class_name} {d.distance:.1f}m"
        cv2.putText(overlay, label, (u, max(v - 3, 8)), cv2.FONT_HERSHEY_SIMPLEX, 0.33,
                    (0, 255, 0), 1)  # fmt: skip
    stages = {
        "frame": fr.image,
        "expected": fr.expected,
        "truth": ((fr.object_mask >= 0) * 255).astype(np.uint8),
        "denoised": seg.denoised,
        "equalized": equalize(seg.denoised, 2.0),
        "calibrated": np.clip(seg.calibrated, 0, 255).astype(np.uint8),
        "foreground": seg.foreground,
        "shade": (seg.shade * 255).astype(np.uint8),
        "mask": seg.mask,
        "detections": overlay,
    }
    for name, img in stages.items():
        cv2.imwrite(f"{out_dir}/perception_{name}.png", img)
    for d in dets:
        print(f"detection: {d.class_name} at ({d.x:.2f}, {d.y:.2f}) d={d.distance:.2f} m "
              f"zeta={d.confidence:.2f}")  # fmt: skip
    for o in objs:
        print(f"truth: {CLASSES[int(o[6])]} at ({o[0]:.2f}, {o[1]:.2f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--levels", nargs="*", default=list(LEVELS))
    ap.add_argument("--figures", default=None, help="write the stage images to this folder")
    args = ap.parse_args()
    if args.figures:
        save_figures(args.figures)
        return
    print("| level | frames | objects | recall | precision | median err <= 5 m (m) | "
          "class. acc. | pipeline ms CPU / wall | incl. expected view ms CPU / wall |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for level in args.levels:
        r = run_level(level, args.frames, args.seed)
        print(
            f"| {level} | {r['frames']} | {r['objects']} | {r['recall']:.3f} | "
            f"{r['precision']:.3f} | {r['median_err_5m']:.3f} | {r['accuracy']:.3f} | "
            f"{r['cpu_pipeline']:.1f} / {r['ms_pipeline']:.1f} | "
            f"{r['cpu_with_render']:.1f} / {r['ms_with_render']:.1f} |",
            flush=True,
        )
    print("\nlevels (gain, response gamma, max gradient, max shadow, noise sigma, blur sigma):")
    for k, v in LEVELS.items():
        print(f"- {k}: {v}")


if __name__ == "__main__":
    main()
