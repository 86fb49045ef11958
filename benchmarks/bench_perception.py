"""Benchmark of the visual obstacle positioning pipeline on the paper's 30x30 layout.

Generates frames with 1-3 unoccluded obstacles (robot, worker, cart) up to 8 m away under
three condition levels (nominal, hard, extreme: lighting gain, response gamma, uneven light,
cast shadows, sensor noise, blur), runs the whole pipeline on each and prints Markdown tables:
recall, precision, median position error within 5 m, classification accuracy, time per frame
(median per-frame ``time.process_time()`` CPU time and wall time, with the expected view cached
and with it produced from the pose: the headline figure, checked against the 5 ms target),
the per-stage CPU medians, and the same figures for the previous implementation
(``Perception(method="reference")``, numpy stages, its own templates) on the same frames in the
same run, as ratios. The load average is printed with the figures (the machine is shared).

Usage::

    .venv/bin/python benchmarks/bench_perception.py [--frames 150] [--seed 0] [--no-reference]
    .venv/bin/python benchmarks/bench_perception.py --stages --frames 80   # per-stage ratios
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

import numpy as np

from acodwa_env.layouts import Layout, load_layout, parse_ascii
from acodwa_env.perception import CLASSES, LightingConfig, Perception, make_object
from acodwa_env.perception.render import Renderer

LEVELS = {
    # name: (gain range, response gamma range, gradient max, shadow strength max, noise, blur)
    "nominal": ((0.7, 1.3), (0.9, 1.1), 0.0, 0.5, 3.0, 0.6),
    "hard": ((0.45, 1.8), (0.75, 1.35), 0.25, 0.6, 7.0, 1.0),
    "extreme": ((0.3, 2.4), (0.6, 1.6), 0.4, 0.7, 14.0, 1.5),
}
MATCH_RADIUS = 0.75  # m: a detection within this distance of a true centre is a hit
TARGET_MS = 5.0  # the acceptance criterion: whole pipeline per 320 x 240 frame, CPU
STAGES = ("expected", "segment", "interpret")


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


class _Score:
    """Hits, detections and timings of one implementation over the frames of a level."""

    def __init__(self) -> None:
        self.n_det = self.n_hit = self.n_cls = 0
        self.errs: list[float] = []
        self.t: dict[str, list[float]] = {
            k: [] for k in ("cpu_total", "wall_total", "cpu_cached", "wall_cached", *STAGES)
        }

    def add(self, dets, objs, pose) -> None:
        self.n_det += len(dets)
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
            self.n_hit += 1
            self.n_cls += dets[j].class_name == CLASSES[int(o[6])]
            if math.hypot(o[0] - pose[0], o[1] - pose[1]) <= 5.0:
                self.errs.append(dist[j])

    def summary(self, n_frames: int, n_true: int) -> dict[str, float]:
        med = {k: 1e3 * statistics.median(v) if v else math.nan for k, v in self.t.items()}
        return {
            "frames": n_frames,
            "objects": n_true,
            "recall": self.n_hit / max(n_true, 1),
            "precision": self.n_hit / max(self.n_det, 1),
            "median_err_5m": statistics.median(self.errs) if self.errs else math.nan,
            "accuracy": self.n_cls / max(self.n_hit, 1),
            "ms_pipeline": med["wall_cached"],
            "ms_with_render": med["wall_total"],
            "cpu_pipeline": med["cpu_cached"],
            "cpu_with_render": med["cpu_total"],
            **{f"cpu_{k}": med[k] for k in STAGES},
        }


def _time_frame(perc: Perception, fr, pose, objs, score: _Score) -> None:
    """Times one frame: whole pipeline from the pose (expected view produced), then cached."""
    # the simulator has just rendered the frame (as in the env): same cache state for both
    perc.renderer.render(pose, objs, with_expected=False)
    perc.clear_cache()  # the expected view is produced from the pose, as for a new pose
    stage: dict[str, float] = {}
    t0, c0 = time.perf_counter(), time.process_time()
    dets, _ = perc.detect_stages(fr.image, pose, timings=stage)
    t1, c1 = time.perf_counter(), time.process_time()
    perc.detect_stages(fr.image, pose)  # same pose again: expected view cached
    t2, c2 = time.perf_counter(), time.process_time()
    score.t["wall_total"].append(t1 - t0)
    score.t["cpu_total"].append(c1 - c0)
    score.t["wall_cached"].append(t2 - t1)
    score.t["cpu_cached"].append(c2 - c1)
    for k in STAGES:
        score.t[k].append(stage[k])
    score.add(dets, objs, pose)


def _frames(perc: Perception, layout: Layout, level: str, n_frames: int, seed: int) -> list:
    """``(pose, objects, rendered frame)`` of up to ``n_frames`` sampled views at ``level``."""
    w, h = layout.grid.width, layout.grid.height
    free = parse_ascii("\n".join(["." * w] * h), name="open", resolution=layout.grid.resolution)
    open_view = Renderer(free, perc.camera_config, walls=False)
    rng = np.random.default_rng(seed)
    frames = []
    for _ in range(n_frames):
        sample = sample_frame(perc, open_view, rng)
        if sample is None:
            continue
        pose, objs = sample
        frames.append((pose, objs, perc.render(pose, objs, rng, sample_lighting(level, rng))))
    return frames


def run_level(
    level: str, n_frames: int, seed: int, reference: bool = True
) -> tuple[dict[str, float], dict[str, float] | None]:
    """Accuracy and timings of a level: ``(kernel, reference or None)``."""
    _, _, _, _, noise, blur = LEVELS[level]
    layout = load_layout("paper_30x30")
    cam = {"noise_std": noise, "blur_sigma": blur}
    perc = Perception(layout, cam)
    ref = Perception(layout, cam, method="reference") if reference else None
    frames = _frames(perc, layout, level, n_frames, seed)
    n_true = sum(len(objs) for _, objs, _ in frames)
    # each implementation times all frames in turn (not interleaved: the other's working set
    # would sit in the caches); compiled kernels are loaded before timing
    out = []
    for p in (perc, ref):
        if p is None:
            out.append(None)
            continue
        score = _Score()
        p.detect(frames[0][2].image, frames[0][0])
        for pose, objs, fr in frames:
            _time_frame(p, fr, pose, objs, score)
        out.append(score.summary(n_frames, n_true))
    return out[0], out[1]


def stage_ratios(n_frames: int, seed: int) -> None:
    """Prints CPU medians of each compiled stage against its numpy reference (Markdown).

    Nominal frames; kernel and reference are called alternately on each frame (so both see
    the other's cache footprint), OpenCV single-threaded for both.
    """
    import cv2

    from acodwa_env.perception import pipeline as pl
    from acodwa_env.perception import templates as tp

    _, _, _, _, noise, blur = LEVELS["nominal"]
    layout = load_layout("paper_30x30")
    cam = {"noise_std": noise, "blur_sigma": blur}
    perc = Perception(layout, cam)
    ref = Perception(layout, cam, templates=perc.templates, method="reference")
    r, cfg, camera = perc.renderer, perc.pipeline_config, perc.camera
    data = []
    for pose, _, fr in _frames(perc, layout, "nominal", n_frames, seed):
        exp, floor, bg = perc.expected(pose)
        seg = pl.segment(fr.image, exp, cfg, floor, bg)
        data.append((pose, fr.image, exp, floor, bg, pl.denoise(fr.image), seg))

    def fresh(method: str):
        def run(d):
            r._cache_key = None
            return r.expected(d[0], method)

        return run

    pairs = {
        "expected view + floor mask from the pose": (fresh("kernel"), fresh("reference")),
        "eq (6) fit": (
            lambda d: pl.fit_photometric(d[5], d[4]),
            lambda d: pl.fit_photometric_reference(d[5], d[4]),
        ),
        "segmentation (eqs 3-7, shade, morphology, contours)": (
            lambda d: pl.segment(d[1], d[2], cfg, d[3], d[4]),
            lambda d: pl.segment_reference(d[1], d[2], cfg, d[3], d[4]),
        ),
        "level profiles (all blobs of a frame)": (
            lambda d: [tp.level_profile(b, camera) for b in d[6].blobs],
            lambda d: [tp.level_profile_reference(b, camera) for b in d[6].blobs],
        ),
        "eq (8) edge features (all blobs of a frame)": (
            lambda d: [tp.edge_feature(d[6].denoised, b, camera) for b in d[6].blobs],
            lambda d: [tp.edge_feature_reference(d[6].denoised, b, camera) for b in d[6].blobs],
        ),
        "interpretation (all blobs, splits included)": (
            lambda d: [perc._explain(d[6].denoised, b, cfg.split_depth, False) for b in d[6].blobs],
            lambda d: [ref._explain(d[6].denoised, b, cfg.split_depth, False) for b in d[6].blobs],
        ),
    }
    prev = cv2.getNumThreads()
    cv2.setNumThreads(1)
    print(f"load average at start (1, 5, 15 min): {_load()}; {len(data)} nominal frames")
    print("| stage | kernel ms CPU | reference ms CPU | ratio |")
    print("|---|---|---|---|")
    try:
        for name, (fk, fr) in pairs.items():
            tk: list[float] = []
            tr: list[float] = []
            for _ in range(3):
                for d in data:
                    c = time.process_time()
                    fk(d)
                    tk.append(time.process_time() - c)
                    c = time.process_time()
                    fr(d)
                    tr.append(time.process_time() - c)
            mk, mr = 1e3 * statistics.median(tk), 1e3 * statistics.median(tr)
            print(f"| {name} | {mk:.3f} | {mr:.3f} | {mr / mk:.1f}x |", flush=True)
    finally:
        cv2.setNumThreads(prev)
    print(f"load average at end (1, 5, 15 min): {_load()}")


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f}, {five:.2f}, {fifteen:.2f}"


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
    ap.add_argument(
        "--stages", action="store_true",
        help="only the per-stage kernel / reference ratios (nominal frames)",
    )  # fmt: skip
    ap.add_argument(
        "--no-reference", action="store_true",
        help="skip the previous implementation (no ratios; about 3x faster)",
    )  # fmt: skip
    args = ap.parse_args()
    if args.figures:
        save_figures(args.figures)
        return
    if args.stages:
        stage_ratios(args.frames, args.seed)
        return
    print(f"load average at start (1, 5, 15 min): {_load()}")
    print("| level | frames | objects | recall | precision | median err <= 5 m (m) | "
          "class. acc. | pipeline ms CPU / wall | incl. expected view ms CPU / wall |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    results = {}
    for level in args.levels:
        r, ref = run_level(level, args.frames, args.seed, not args.no_reference)
        results[level] = (r, ref)
        print(
            f"| {level} | {r['frames']} | {r['objects']} | {r['recall']:.3f} | "
            f"{r['precision']:.3f} | {r['median_err_5m']:.3f} | {r['accuracy']:.3f} | "
            f"{r['cpu_pipeline']:.1f} / {r['ms_pipeline']:.1f} | "
            f"{r['cpu_with_render']:.1f} / {r['ms_with_render']:.1f} |",
            flush=True,
        )
    print(f"load average at end (1, 5, 15 min): {_load()}")
    if not args.no_reference:
        print("\nPrevious implementation (method='reference'), same frames, same run:\n")
        print("| level | recall | precision | median err <= 5 m (m) | class. acc. | "
              "pipeline ms CPU / wall | incl. expected view ms CPU / wall | "
              "speed-up CPU, pipeline / incl. expected view |")  # fmt: skip
        print("|---|---|---|---|---|---|---|---|")
        for level, (r, ref) in results.items():
            print(
                f"| {level} | {ref['recall']:.3f} | {ref['precision']:.3f} | "
                f"{ref['median_err_5m']:.3f} | {ref['accuracy']:.3f} | "
                f"{ref['cpu_pipeline']:.1f} / {ref['ms_pipeline']:.1f} | "
                f"{ref['cpu_with_render']:.1f} / {ref['ms_with_render']:.1f} | "
                f"{ref['cpu_pipeline'] / r['cpu_pipeline']:.1f}x / "
                f"{ref['cpu_with_render'] / r['cpu_with_render']:.1f}x |"
            )
    print("\nStage medians, ms CPU (expected view from the pose; segmentation eqs 3-7, shade,")
    print("morphology, contours; interpretation eq 8, splits, eq 2), per frame:\n")
    print("| level | expected view | segmentation | interpretation |"
          + (" reference (same stages) | ratio |" if not args.no_reference else ""))  # fmt: skip
    print("|---|---|---|---|" + ("---|---|" if not args.no_reference else ""))
    for level, (r, ref) in results.items():
        row = " | ".join(f"{r[f'cpu_{k}']:.2f}" for k in STAGES)
        extra = ""
        if ref is not None:
            extra = (
                " "
                + " / ".join(f"{ref[f'cpu_{k}']:.2f}" for k in STAGES)
                + " | "
                + " / ".join(f"{ref[f'cpu_{k}'] / max(r[f'cpu_{k}'], 1e-9):.1f}x" for k in STAGES)
                + " |"
            )
        print(f"| {level} | {row} |{extra}")
    nominal = results.get("nominal", next(iter(results.values())))[0]
    met = nominal["cpu_with_render"] <= TARGET_MS
    print(
        f"\nTarget <= {TARGET_MS:.0f} ms per frame for the whole pipeline incl. the expected view "
        f"(median CPU, {'nominal' if 'nominal' in results else args.levels[0]}): "
        f"{nominal['cpu_with_render']:.2f} ms -> {'MET' if met else 'NOT MET'}"
    )
    print("\nlevels (gain, response gamma, max gradient, max shadow, noise sigma, blur sigma):")
    for k, v in LEVELS.items():
        print(f"- {k}: {v}")


if __name__ == "__main__":
    main()
