"""Stall forensics: every stretch in which a robot stops making progress, and why.

Runs the episodes of ``scripts/contact_forensics.py`` (same loop, same arguments) with a per-step
trace of every robot (pose, measured and commanded (v, ω), controller mode, |U|, goal distance,
escape or back-off phase, number of plans, the nearest robot), finds the stuck stretches of the
deadlock metric (``acodwa_env.metrics.stuck_intervals``: goal unreached and under 0.2 m gained
over 5 s) and classifies each by cause (:func:`classify`). Prints stretches and seconds by
cause x policy, then the outcomes (success, deadlock seconds per robot).

Usage::

    .venv/bin/python scripts/stall_forensics.py --policies aco_dwa,astar_dwa \
        --layouts generated:0,generated:1 --seeds 0:5 --min-distance 15 --steps 700 --jobs 2
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from contact_forensics import (  # noqa: E402
    TRACE_FIELDS,
    parse_seeds,
    reclassified,
    report,
    run_jobs,
    run_one,
)

from acodwa_env.metrics import DEADLOCK_PROGRESS, DEADLOCK_WINDOW, stuck_intervals  # noqa: E402

#: a stretch this close to the goal (m) is a stop short of it
NEAR_GOAL = 1.0
#: a robot centre this close (m) makes a standoff
ROBOT_NEAR = 1.3
#: |U| at most this (one row of the 9 x 21 window, the turns in place) with u = 0 chosen: the
#: objective had nothing but turns in place to choose from
TURNS_ONLY = 21


def stretches(rows: list[tuple[Any, ...]], dt: float) -> list[dict[str, Any]]:
    """The stuck stretches of one robot's trace: rows (start, end) and their features."""
    if len(rows) < 2:
        return []
    col = {f: i for i, f in enumerate(TRACE_FIELDS)}
    d = np.array([r[col["goal_distance"]] for r in rows])
    active = np.ones(d.size, dtype=bool)
    active[1:] &= d[1:] - d[:-1] < 1.0  # a new goal (handling mode) restarts the count
    stuck = stuck_intervals(d, active, max(1, round(DEADLOCK_WINDOW / dt)), DEADLOCK_PROGRESS)
    out = []
    k = 0
    while k < stuck.size:
        if not stuck[k]:
            k += 1
            continue
        j = k
        while j < stuck.size and stuck[j]:
            j += 1
        seg = rows[k : j + 1]
        out.append({"start": seg[0][0], "seconds": round((j - k) * dt, 1), **features(seg)})
        k = j
    return out


def features(seg: list[tuple[Any, ...]]) -> dict[str, Any]:
    """What the robot did during one stuck stretch."""
    col = {f: i for i, f in enumerate(TRACE_FIELDS)}
    modes = Counter(r[col["mode"]] for r in seg)
    n = len(seg)
    xy = np.array([(r[col["x"]], r[col["y"]]) for r in seg])
    w_cmd = np.array([r[col["w_cmd"]] for r in seg])
    v_cmd = np.array([r[col["v_cmd"]] for r in seg])
    v_meas = np.array([r[col["v_meas"]] for r in seg])
    turning = w_cmd[np.abs(w_cmd) > 0.2]
    n_ok = np.array([r[col["n_admissible"]] for r in seg])
    dwa = np.array([r[col["mode"]] in ("dwa", "turn_in_place") for r in seg])
    escapes = [r[col["escape"]] for r in seg]
    entries = sum(1 for a, b in itertools.pairwise(escapes) if b and not a)
    return {
        "modes": {m: round(c / n, 2) for m, c in modes.most_common()},
        "travel": round(float(np.hypot(*np.diff(xy, axis=0).T).sum()), 2),
        "goal_distance": round(float(np.median([r[col["goal_distance"]] for r in seg])), 2),
        "nearest_robot": round(float(np.median([r[col["nearest_robot"]] for r in seg])), 2),
        "flips": int((np.diff(np.sign(turning)) != 0).sum()) if turning.size else 0,
        "pushing": round(float(np.mean((v_cmd > 0.1) & (np.abs(v_meas) < 0.05))), 2),
        "turns_only": round(float(np.mean(dwa & (v_cmd < 0.02) & (n_ok <= TURNS_ONLY))), 2),
        "escape_entries": entries + (1 if escapes[0] else 0),
        "replans": int(seg[-1][col["plans"]] - seg[0][col["plans"]]),
        "x": seg[0][col["x"]], "y": seg[0][col["y"]],
    }  # fmt: skip


def classify(s: dict[str, Any]) -> str:
    """The cause of one stuck stretch (first rule that applies).

    - ``robot_standoff``: another robot's centre within 1.3 m for most of the stretch;
    - ``near_goal``: stopped within 1 m of the goal without arriving (tolerance vs stop rule);
    - ``turns_only``: for over 30 % of the stretch the objective stood with nothing but turns in
      place admissible (|U| ≤ 21, u = 0: the turn-room rule or the turn sweep left no motion);
    - ``escape_repeats``: the stall escape began twice or more (escape and objective undo each
      other: yield away, turn back);
    - ``escape_loop``: one escape (or tracker back-off) held most of the stretch;
    - ``no_admissible``: U = ∅ (eq 17, braking) most of the stretch: no admissible command;
    - ``ttc_stop``: the tracker's time-to-collision stop most of the stretch;
    - ``detour``: the robot drove on (> 0.2 m/s on average) but not towards the goal: a path
      around shelves, a metric stretch rather than a stall;
    - ``oscillation``: the turn command flipped sign more than once per 2 s;
    - ``pushing``: commanding forward motion without moving;
    - ``dwa_stand``: the objective chose to stand or to turn on the spot.

    ``+replan`` is appended when the policy replanned during the stretch and stayed stuck.
    """
    sec = max(s["seconds"], 1e-9)
    modes = s["modes"]
    escape = sum(f for m, f in modes.items() if m.startswith("escape:"))
    if s["nearest_robot"] < ROBOT_NEAR:
        cause = "robot_standoff"
    elif s["goal_distance"] < NEAR_GOAL:
        cause = "near_goal"
    elif s["turns_only"] > 0.3:
        cause = "turns_only"
    elif s["escape_entries"] >= 2:
        cause = "escape_repeats"
    elif escape > 0.5:
        cause = "escape_loop"
    elif modes.get("brake", 0) > 0.4:
        cause = "no_admissible"
    elif modes.get("stop", 0) > 0.4:
        cause = "ttc_stop"
    elif s["travel"] > 0.2 * sec:
        cause = "detour"
    elif s["flips"] > 0.5 * sec:
        cause = "oscillation"
    elif s["pushing"] > 0.4:
        cause = "pushing"
    else:
        cause = "dwa_stand"
    return cause + ("+replan" if s["replans"] else "")


def analyse(result: dict[str, Any]) -> list[dict[str, Any]]:
    """The classified stuck stretches of one episode."""
    out = []
    for robot, rows in (result["trace"] or {}).items():
        for s in stretches(rows, result["dt"]):
            s.update(robot=int(robot), seed=result["seed"], layout=result["layout"])
            s.update(policy=result["policy"], cause=classify(s))
            out.append(s)
    return out


def run_traced(*args: Any) -> dict[str, Any]:
    """One traced episode, reduced to its outcome and stuck stretches (no raw trace)."""
    traced: dict[str, Any] = {"trace": True}  # the job tuples stop before run_one's trace
    r = run_one(*args, **traced)
    r["stalls"] = analyse(r)
    r["trace"] = None
    return r


def table(results: list[dict[str, Any]], policies: list[str]) -> str:
    """Markdown tables: stuck stretches (count / seconds) by cause x policy, then outcomes."""
    stalls = [s for r in results for s in r["stalls"]]
    causes = Counter(s["cause"] for s in stalls)
    lines = ["| cause | " + " | ".join(policies) + " |", "|" + "---|" * (len(policies) + 1)]
    for c in sorted(causes, key=lambda c: -causes[c]):
        cells = []
        for p in policies:
            mine = [s for s in stalls if s["policy"] == p and s["cause"] == c]
            cells.append(f"{len(mine)} / {sum(s['seconds'] for s in mine):.0f} s")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    lines += ["", "| policy | episodes | robots | success | tasks | stuck s per robot | "
              "shelf/wall per robot |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for p in policies:
        rs = [r for r in results if r["policy"] == p]
        robots = max(sum(r["robots"] for r in rs), 1)
        stuck = sum(s["seconds"] for s in stalls if s["policy"] == p)
        succ = sum(r["success"] * r["robots"] for r in rs) / robots
        static = sum(r["counts"].get("static", 0) for r in rs)
        lines.append(
            f"| {p} | {len(rs)} | {robots} | {succ:.2f} | {sum(r['tasks'] for r in rs)} | "
            f"{stuck / robots:.1f} | {static / robots:.3f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policies", default="aco_dwa,aco_dwa_fixed,astar_dwa,aco,ga")
    ap.add_argument("--layouts", default="paper_30x30", help="comma list of layout[:cell_size]")
    ap.add_argument("--scenario", choices=("single", "corner", "fleet"), default="single")
    ap.add_argument("--seeds", default="0:10", help="'0:10' or '0,1,2'")
    ap.add_argument("--steps", type=int, default=700, help="max control steps per episode")
    ap.add_argument("--robots", type=int, default=4, help="fleet size (fleet scenario)")
    ap.add_argument("--workers", type=int, default=0, help="walking workers (fleet scenario)")
    ap.add_argument("--min-distance", type=float, default=15.0, help="task min. distance, m")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", default=None, help="write the stretches and outcomes here")
    ap.add_argument("--stalls", action="store_true", help="print every stuck stretch")
    ap.add_argument("--load", default=None, help="reclassify and print a --json file instead")
    args = ap.parse_args(argv)
    policies = args.policies.split(",")
    if args.load:
        return report(reclassified(args.load, "stalls", classify), "stalls", policies, table)
    jobs = [
        (p, lay, args.scenario, s, args.steps, args.robots, args.workers, args.min_distance)
        for p in policies
        for lay in args.layouts.split(",")
        for s in parse_seeds(args.seeds)
    ]
    t0 = time.perf_counter()
    results = run_jobs(run_traced, jobs, args.jobs)
    return report(results, "stalls", policies, table, show=args.stalls, json_path=args.json, t0=t0)


if __name__ == "__main__":
    raise SystemExit(main())
