"""Plots of a run folder (matplotlib, Agg) and the episode video (imageio).

* ``plots/bar_<metric>.png``: mean ± 95 % CI per policy, grouped by scenario.
* ``plots/trajectories_<scenario>.png``: executed trajectories on the layout for the first seed of
  each policy (the paper's Fig. 3), with the global plan dashed where the policy reports one.
* ``plots/convergence_<scenario>.png``: best-so-far cost vs iteration (median and IQR over seeds)
  of every policy whose ``stats()`` has a trace (ACO, GA, ACO-DWA's global stage).
* ``video/<scenario>__<policy>__<seed>.gif|mp4``: one rendered multi-robot episode.

A failing plot is reported on stderr and does not fail the run: the results are already stored.
"""

from __future__ import annotations

import sys
import traceback
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from baselines.evaluation.experiment import ExperimentConfig
from baselines.evaluation.report import metric_description, record_outputs
from baselines.evaluation.runner import EpisodeTask, run_episode, safe_name

BAR_METRICS = (
    "success", "collision_free_success", "collisions_robot", "collisions_static",
    "collisions_obstacle", "near_misses", "path_length", "path_ratio", "turns", "plan_turns",
    "time_to_goal", "throughput_per_min", "convergence_iter", "plan_time_ms", "step_time_mean_ms",
    "events_per_task", "events_per_100m", "spl", "barn_score", "deadlock_time",
)  # fmt: skip


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError as exc:
        raise ImportError(
            "plots need matplotlib: pip install 'acodwa_env[eval]' (or pass --no-plots)"
        ) from exc

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def bar_charts(folder: Path, summary: Mapping[str, Any]) -> list[Path]:
    """One grouped bar chart per metric with data."""
    plt = _pyplot()
    out = []
    table = summary["table"]
    scenarios = list(table)
    policies = list(dict.fromkeys(p for sc in table.values() for p in sc))
    for metric in BAR_METRICS:
        if all(
            table[s].get(p, {}).get(metric, {}).get("n", 0) == 0
            for s in scenarios
            for p in policies
        ):
            continue
        fig, ax = plt.subplots(figsize=(max(5, 1.2 * len(scenarios) * len(policies) / 2), 3.5))
        width = 0.8 / max(len(policies), 1)
        for j, p in enumerate(policies):
            d = [table[s].get(p, {}).get(metric, {}) for s in scenarios]
            mean = [x.get("mean", np.nan) for x in d]
            err = [
                [x.get("mean", np.nan) - x.get("mean_low", np.nan) for x in d],
                [x.get("mean_high", np.nan) - x.get("mean", np.nan) for x in d],
            ]
            xs = np.arange(len(scenarios)) + (j - (len(policies) - 1) / 2) * width
            ax.bar(xs, mean, width, yerr=np.nan_to_num(err), capsize=2, label=p)
        ax.set_xticks(np.arange(len(scenarios)), scenarios)
        ax.set_ylabel(metric_description(metric))
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        path = folder / "plots" / f"bar_{metric}.png"
        fig.savefig(path, dpi=110)
        record_outputs(folder, path)
        plt.close(fig)
        out.append(path)
    return out


def _load(folder: Path, scenario: str, policy: str, seed: int) -> dict[str, np.ndarray] | None:
    path = folder / "trajectories" / (safe_name(scenario, policy, seed) + ".npz")
    if not path.exists():
        return None
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _robots(arrays: Mapping[str, np.ndarray], suffix: str) -> list[str]:
    return sorted({k.split("/")[0] for k in arrays if k.endswith("/" + suffix)})


def trajectory_plot(folder: Path, scenario: str, policies: Sequence[str], seed: int) -> Path | None:
    """Trajectories of every policy on the layout (one panel per policy if several robots)."""
    plt = _pyplot()
    data = {p: a for p in policies if (a := _load(folder, scenario, p, seed)) is not None}
    data = {p: a for p, a in data.items() if "grid_occupied" in a}
    if not data:
        return None
    multi = max(len(_robots(a, "poses")) for a in data.values()) > 1
    panels = list(data) if multi else ["all"]
    cols = min(len(panels), 4)
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), squeeze=False)
    colours = plt.get_cmap("tab10")
    for ax, panel in zip(axes.flat, panels, strict=False):
        first = next(iter(data.values()))
        occ, res, org = (
            first["grid_occupied"],
            float(first["grid_resolution"]),
            first["grid_origin"],
        )
        ext = (org[0], org[0] + occ.shape[1] * res, org[1], org[1] + occ.shape[0] * res)
        ax.imshow(occ, origin="lower", extent=ext, cmap="Greys", vmin=0, vmax=1.5)
        for j, (p, arr) in enumerate(data.items()):
            if panel not in ("all", p):
                continue
            for i, r in enumerate(_robots(arr, "poses")):
                c = colours((i if multi else j) % 10)
                xy = arr[f"{r}/poses"]
                ax.plot(
                    xy[:, 0], xy[:, 1], color=c, lw=1.2, label=p if i == 0 and not multi else None
                )
                if f"{r}/points" in arr:
                    pts = arr[f"{r}/points"]
                    ax.plot(pts[:, 0], pts[:, 1], "--", color=c, lw=0.7, alpha=0.7)
                ax.plot(*arr[f"{r}/start"][:2], "o", color=c, ms=4)
                ax.plot(*arr[f"{r}/goal"][:2], "*", color=c, ms=7)
        ax.set_title(
            f"{scenario}, seed {seed}" + ("" if panel == "all" else f": {panel}"), fontsize=9
        )
        ax.set_aspect("equal")
        if not multi:
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(panels) :]:
        ax.axis("off")
    fig.tight_layout()
    path = folder / "plots" / f"trajectories_{safe_name(scenario)}.png"
    fig.savefig(path, dpi=110)
    record_outputs(folder, path)
    plt.close(fig)
    return path


def convergence_plot(
    folder: Path, scenario: str, policies: Sequence[str], seeds: Sequence[int]
) -> Path | None:
    """Best-so-far cost vs iteration: median and IQR over seeds (robot_0's global plan)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.8))
    drawn = False
    for p in policies:
        traces = []
        for s in seeds:
            a = _load(folder, scenario, p, s)
            if a is not None and "robot_0/trace" in a and a["robot_0/trace"].size > 1:
                traces.append(a["robot_0/trace"])
        if not traces:
            continue
        n = max(t.size for t in traces)
        m = np.stack([np.pad(t, (0, n - t.size), mode="edge") for t in traces])
        m = np.where(np.isfinite(m), m, np.nan)
        it = np.arange(1, n + 1)
        med = np.nanmedian(m, axis=0)
        ax.plot(it, med, label=f"{p} (n={len(traces)})")
        if len(traces) > 1:
            ax.fill_between(
                it, np.nanpercentile(m, 25, axis=0), np.nanpercentile(m, 75, axis=0), alpha=0.2
            )
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax.set_xlabel("iteration")
    ax.set_ylabel("best-so-far path cost, m")
    ax.set_title(f"convergence, {scenario}", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = folder / "plots" / f"convergence_{safe_name(scenario)}.png"
    fig.savefig(path, dpi=110)
    record_outputs(folder, path)
    plt.close(fig)
    return path


def write_video(folder: Path, exp: ExperimentConfig, envs: Mapping[str, Any]) -> Path | None:
    """Renders the configured episode again (deterministic) and writes it with imageio."""
    import imageio.v2 as imageio

    spec = exp.video
    if spec is None:
        return None
    scenario = spec.scenario or list(exp.scenarios)[-1]
    by_label = {p.name: p for p in exp.policies}
    label = spec.policy or (exp.baseline if exp.baseline in by_label else exp.policies[0].name)
    if scenario not in envs or label not in by_label:
        raise ValueError(
            f"video.scenario {scenario!r} or video.policy {label!r} is not in the experiment"
        )
    seed = spec.seed if spec.seed is not None else exp.seed_list(scenario)[0]
    task = EpisodeTask(
        scenario, envs[scenario].model_dump(mode="json"), by_label[label], seed, exp.env_entry_point
    )
    res = run_episode(task, render=True, max_frames=spec.max_frames)
    if res.error:
        raise RuntimeError(f"the video episode crashed:\n{res.error}")
    frames: list[Any] = [f for f in res.frames if f is not None and f.ndim == 3]
    if not frames:
        return None
    out = folder / "video"
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{safe_name(scenario, label, seed)}.{spec.format}"
    if spec.format == "gif":
        imageio.mimsave(path, frames, duration=1.0 / spec.fps, loop=0)
    else:
        imageio.mimsave(path, frames, fps=spec.fps, macro_block_size=1)
    record_outputs(folder, path)
    return path


def make_all(folder: Path, exp: ExperimentConfig, envs: Mapping[str, Any]) -> list[Path]:
    """Every plot and the video (each scenario's own seeds); failures are reported, not raised."""
    import json

    made: list[Path] = []
    (folder / "plots").mkdir(parents=True, exist_ok=True)
    labels = [p.name for p in exp.policies]

    def attempt(what: str, fn: Callable[[], Any]) -> None:
        try:
            r = fn()
        except Exception:  # a plot must never lose the results
            print(f"warning: {what} failed:\n{traceback.format_exc()}", file=sys.stderr)
            return
        made.extend([r] if isinstance(r, Path) else [x for x in (r or []) if isinstance(x, Path)])

    if exp.plots:
        summary = json.loads((folder / "summary.json").read_text())
        attempt("bar charts", lambda: bar_charts(folder, summary))
        for sc in exp.scenarios:
            seeds = exp.seed_list(sc)
            attempt(f"trajectories of {sc}", partial(trajectory_plot, folder, sc, labels, seeds[0]))
            attempt(f"convergence of {sc}", partial(convergence_plot, folder, sc, labels, seeds))
    if exp.video is not None:
        attempt("video", lambda: write_video(folder, exp, envs))
    return made
