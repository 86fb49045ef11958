"""The fleet section's table and paired verdicts from a run of configs/experiments/fleet.yaml.

Usage::

    python scripts/fleet_report.py results/fleet [--baseline fleet_prioritized]

Every number comes from the run folder's ``results.csv`` (per-episode means over the robots,
:func:`baselines.evaluation.report.episode_means`). Prints, as Markdown:

- per scenario and policy, the mean per robot of the robot-robot, shelf and worker events, the
  tasks completed and the deadlock time, the episodes with a robot-robot event, the longest
  single dependency wait of any robot (``longest_dependency_wait_steps`` times the control
  period ``--dt``, 0.1 s by default; the coordinated fleet only) and the longest stall of any
  robot (``longest_stall``: under 0.2 m of progress along the floor plan in 5 s with the goal
  unreached, whatever the cause: a wait, no plan, a worker; every policy);
- the paired comparisons, stratified by scenario, with Holm's correction over all of them:
  the coordinated baseline against the reactive stack with the most tasks per robot (tasks,
  expected higher), and every ``<stack>+priority`` against ``<stack>`` (robot-robot events and
  deadlock time expected lower, tasks without expectation).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from baselines.evaluation import report as rep
from baselines.evaluation import statistics as st
from baselines.evaluation.recorder import read_csv_rows

COLUMNS = (
    ("collisions_robot", "robot-robot events"),
    ("collisions_static", "shelf/wall events"),
    ("collisions_obstacle", "worker events"),
    ("tasks_completed", "tasks completed"),
    ("deadlock_time", "deadlock time, s"),
)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("folder", type=Path)
    p.add_argument("--baseline", default="fleet_prioritized")
    p.add_argument("--dt", type=float, default=0.1, help="the env's control period, s")
    args = p.parse_args(argv)
    rows = [r for r in read_csv_rows(args.folder / "results.csv") if r["status"] == "ok"]
    dt = args.dt
    means = rep.episode_means(rows)
    scenarios = sorted({r["scenario"] for r in rows})
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    print("| scenario | policy | episodes | " + " | ".join(n for _, n in COLUMNS), end="")
    print(" | episodes with a robot-robot event | longest dependency wait, s | longest stall, s |")
    print("|---" * (len(COLUMNS) + 6) + "|")
    for sc in scenarios:
        for pol in policies:
            m = means.get((sc, pol))
            if m is None:
                continue
            cells = [f"{np.mean(list(m[c].values())):.3g}" for c, _ in COLUMNS]
            hit = sum(v > 0 for v in m["collisions_robot"].values())
            waits = [
                float(r["longest_dependency_wait_steps"])
                for r in rows
                if r["scenario"] == sc and r["policy"] == pol and r["longest_dependency_wait_steps"]
            ]
            wait = f"{max(waits) * dt:.1f}" if waits else "–"
            stall = _longest_stall([r for r in rows if r["scenario"] == sc and r["policy"] == pol])
            n = len(m["tasks_completed"])
            print(f"| {sc} | {pol} | {n} | " + " | ".join(cells) + f" | {hit} | {wait} | {stall} |")
    comparisons = []
    for sc in scenarios:
        reactive = [p for p in policies if p != args.baseline and (sc, p) in means]
        if (sc, args.baseline) in means and reactive:
            best = max(
                reactive, key=lambda p: np.mean(list(means[(sc, p)]["tasks_completed"].values()))
            )
            comparisons.append(st.Comparison("tasks_completed", args.baseline, best, (sc,), +1))
    for pol in policies:
        if not pol.endswith("+priority"):
            continue
        plain = pol[: -len("+priority")]
        for metric, direction in (
            ("collisions_robot", -1),
            ("deadlock_time", -1),
            ("tasks_completed", 0),
        ):
            pooled = tuple(sc for sc in scenarios if (sc, pol) in means and (sc, plain) in means)
            if pooled:
                comparisons.append(st.Comparison(metric, pol, plain, pooled, direction))
    print(f"\nPaired comparisons (Holm over {len(comparisons)}):\n")
    for res in st.compare_family(means, comparisons):
        c = res.comparison
        where = ", ".join(c.scenarios)
        print(f"- {c.metric} ({where}): {res.text()}: **{res.verdict}**")
    worst = [
        float(r["longest_dependency_wait_steps"]) * dt
        for r in rows
        if r["policy"] == args.baseline and r["longest_dependency_wait_steps"]
    ]
    if worst:
        print(
            f"\nlongest dependency wait of {args.baseline}: {max(worst):.1f} s over "
            f"{len(worst)} robot-episodes"
        )
    mine = [r for r in rows if r["policy"] == args.baseline]
    stalls = [float(r["longest_stall"]) for r in mine if r.get("longest_stall", "") != ""]
    if stalls:
        over = [r for r in mine if float(r["longest_stall"]) > 20.0]
        verdict = "yes" if not over else "NO"
        print(
            f"longest stall of {args.baseline} (any cause): {max(stalls):.1f} s over "
            f"{len(stalls)} robot-episodes; no wait over 20 s: {verdict}"
        )
        for r in over:
            seconds = float(r["longest_stall"])
            print(f"  - {r['scenario']} seed {r['seed']} {r['robot']}: {seconds:.1f} s")
    return 0


def _longest_stall(rows: list[dict[str, str]]) -> str:
    """The longest ``longest_stall`` of ``rows`` (s), or "–" where the column is missing."""
    values = [float(r["longest_stall"]) for r in rows if r.get("longest_stall", "") != ""]
    return f"{max(values):.1f}" if values else "–"


if __name__ == "__main__":
    raise SystemExit(main())
