"""Soak run: many steps with frequent resets, watching resident memory and step time.

Steps the env ``steps`` times with random actions, resetting every ``reset_every`` steps (and
whenever every robot has finished). Every ``window`` steps it samples the resident set size
(``VmRSS`` from ``/proc/self/status``; psutil is not required) and the median and 95th
percentile of the step times in that window. The run passes when

* RSS grows by less than ``--max-growth-mb`` (20 MB) between the end of the warm-up (the first
  ``--warmup`` steps: numba compilation, caches) and the end, and
* the median step time of the last fifth of the run is within ``--max-drift`` (25 %) of the
  first fifth's (after warm-up).

Run::

    .venv/bin/python scripts/soak.py --steps 100000 --plot docs/img/reliability_soak.png

It prints one JSON report and exits with status 1 when a check failed.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

import acodwa_env


def rss_mb() -> float:
    """Resident set size of this process, MB, from ``/proc/self/status`` (Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS line in /proc/self/status (not Linux?)")


@dataclass
class SoakReport:
    """What one soak run measured.

    Attributes:
        config: the env overrides used.
        steps: control steps executed.
        resets: episodes started.
        sample_steps: step count at each sample.
        rss_mb: resident set size at each sample, MB.
        step_ms_median: median step time in each window, ms.
        step_ms_p95: 95th percentile step time in each window, ms.
        step_ms_mean: mean step time in each window, ms.
        loadavg: the machine's 1-minute load average at the start and at the end (the soak
            shares its cores; preemption shows up in the 95th percentile, not the median).
        rss_growth_mb: RSS at the end minus RSS after warm-up, MB.
        rss_growth_total_mb: RSS at the end minus RSS after the first reset, MB.
        step_drift: median step time of the last fifth over that of the first fifth, minus 1.
        wall_s: wall-clock time, s.
    """

    config: dict
    steps: int = 0
    resets: int = 0
    sample_steps: list[int] = field(default_factory=list)
    rss_mb: list[float] = field(default_factory=list)
    step_ms_median: list[float] = field(default_factory=list)
    step_ms_p95: list[float] = field(default_factory=list)
    step_ms_mean: list[float] = field(default_factory=list)
    loadavg: list[float] = field(default_factory=list)
    rss_growth_mb: float = 0.0
    rss_growth_total_mb: float = 0.0
    step_drift: float = 0.0
    wall_s: float = 0.0


def run_soak(
    steps: int = 100_000,
    *,
    reset_every: int = 500,
    window: int = 1_000,
    warmup: int = 5_000,
    seed: int = 0,
    config: dict | None = None,
) -> SoakReport:
    """Runs the soak and returns its report.

    Args:
        steps: control steps in total.
        reset_every: steps between resets.
        window: steps per sample.
        warmup: steps before the RSS baseline is taken.
        seed: seed of the first reset and of the actions.
        config: env keyword overrides.

    Returns:
        The :class:`SoakReport`.
    """
    cfg = config or {"n_robots": 4, "obstacles": {"n_workers": 2, "n_carts": 1}}
    report = SoakReport(cfg)
    env = acodwa_env.parallel_env(**cfg)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    env.reset(seed=seed)
    report.resets = 1
    report.loadavg.append(os.getloadavg()[0])
    rss0 = rss_mb()
    times: list[float] = []
    since_reset = 0
    for k in range(1, steps + 1):
        if since_reset >= reset_every or not env.agents:
            env.reset()
            report.resets += 1
            since_reset = 0
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        s = time.perf_counter()
        env.step(acts)
        times.append(time.perf_counter() - s)
        since_reset += 1
        if k % window == 0:
            arr = np.asarray(times) * 1e3
            report.sample_steps.append(k)
            report.rss_mb.append(rss_mb())
            report.step_ms_median.append(float(np.median(arr)))
            report.step_ms_p95.append(float(np.quantile(arr, 0.95)))
            report.step_ms_mean.append(float(arr.mean()))
            times.clear()
    report.steps = steps
    report.loadavg.append(os.getloadavg()[0])
    report.wall_s = time.perf_counter() - t0
    gc.collect()
    sample = np.asarray(report.sample_steps)
    rss = np.asarray(report.rss_mb)
    med = np.asarray(report.step_ms_median)
    after = sample >= warmup
    if after.any():
        base = rss[np.argmax(after)]
        report.rss_growth_mb = float(rss[-1] - base)
        fifth = max(1, int(after.sum()) // 5)
        report.step_drift = float(
            np.median(med[after][-fifth:]) / np.median(med[after][:fifth]) - 1
        )
    if len(rss):
        report.rss_growth_total_mb = float(rss[-1] - rss0)
    return report


def plot(report: SoakReport, path: str | Path, warmup: int) -> None:
    """Draws RSS and step time against the step count into ``path`` (PNG, matplotlib Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.asarray(report.sample_steps) / 1000.0
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    ax0.plot(x, report.rss_mb, color="tab:blue")
    ax0.axvline(warmup / 1000.0, color="grey", ls=":", lw=1)
    ax0.set_ylabel("resident memory (MB)")
    ax0.set_title(
        f"soak: {report.steps:,} steps, {report.resets} resets; RSS growth after warm-up "
        f"{report.rss_growth_mb:+.1f} MB, step-time drift {100 * report.step_drift:+.0f} %",
        fontsize=9,
    )
    ax1.plot(x, report.step_ms_median, color="tab:green", label="median")
    ax1.plot(x, report.step_ms_mean, color="tab:blue", lw=0.8, label="mean")
    ax1.plot(x, report.step_ms_p95, color="tab:orange", lw=0.8, label="95th percentile")
    ax1.axvline(warmup / 1000.0, color="grey", ls=":", lw=1, label="end of warm-up")
    ax1.set_yscale("log")
    ax1.set_ylabel("env.step time (ms)")
    load = "/".join(f"{v:.1f}" for v in report.loadavg)
    ax1.set_title(f"2 shared cores, load average {load} (start/end)", fontsize=8)
    ax1.set_xlabel("control steps (thousands)")
    ax1.legend(fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns 0 when both checks held."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=100_000)
    p.add_argument("--reset-every", type=int, default=500)
    p.add_argument("--window", type=int, default=1_000)
    p.add_argument("--warmup", type=int, default=5_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--robots", type=int, default=4)
    p.add_argument("--max-growth-mb", type=float, default=20.0)
    p.add_argument("--max-drift", type=float, default=0.25)
    p.add_argument("--plot", help="PNG to draw the curves into")
    args = p.parse_args(argv)
    cfg = {"n_robots": args.robots, "obstacles": {"n_workers": 2, "n_carts": 1}}
    report = run_soak(
        args.steps, reset_every=args.reset_every, window=args.window, warmup=args.warmup,
        seed=args.seed, config=cfg,
    )  # fmt: skip
    if args.plot:
        plot(report, args.plot, args.warmup)
    ok = report.rss_growth_mb < args.max_growth_mb and abs(report.step_drift) < args.max_drift
    print(json.dumps(asdict(report) | {"ok": ok}))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
