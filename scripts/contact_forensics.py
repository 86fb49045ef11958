"""Contact forensics: every contact event of the navigation stacks, its context and its cause.

Runs episodes with the given policies, layouts and seeds, logs every robot's decision (commanded
(v, ω), the controller mode and the clearance it predicted for the chosen command, from
``NavigationPolicy.decision``) and matches each contact-begin event of the env (the step infos'
``collisions``) with that log and with the ground truth: the robot's measured (v, ω), the other
body's kind (shelf/wall, robot, worker) and which body moved into the other. Each event is
classified by cause (:func:`classify`) and a table of counts by cause x policy is printed.

The ground truth (poses, velocities, the floor plan's exact outline) is used only here, to
measure; the policies see what the evaluation runner gives them.

Scenarios (``--scenario``): ``single`` runs one robot per episode on a random task (one episode
per seed); ``corner`` the paper's corner-to-corner task (the seed varies the policy only);
``fleet`` runs ``--robots`` robots with ``--workers`` walking workers in handling mode
for ``--steps`` steps. Layouts: a packaged name, an ASCII/MovingAI file, or ``file:cell_size``.

Usage::

    .venv/bin/python scripts/contact_forensics.py --policies aco_dwa,astar_dwa \
        --layouts paper_30x30,tests/layouts/kinks_32x22.txt --seeds 0:30 --jobs 2
    .venv/bin/python scripts/contact_forensics.py --scenario fleet --robots 8 --workers 2 \
        --seeds 0:4 --steps 600 --jobs 2
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter, deque
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import acodwa_env  # noqa: E402
from baselines.local_controllers.critics import rectangle_point_distance  # noqa: E402
from baselines.registry import make_policy  # noqa: E402

#: rolling window of decisions kept per robot for the event context, steps
HISTORY = 10
#: below this measured speed (m/s) and turn rate (rad/s) a robot is standing
STANDING = (0.05, 0.1)


def shelf_outline(
    occupied: np.ndarray, resolution: float, origin: tuple[float, float], spacing: float = 0.02
) -> np.ndarray:
    """Points (k, 2) every ``spacing`` m on the edges between free cells and shelves or the edge.

    The exact floor-plan outline that the pymunk shelves and walls have (ground truth, for the
    forensics only).
    """
    pad = np.pad(occupied, 1, constant_values=True)
    n = max(round(resolution / spacing), 1)
    s = (np.arange(n) + 0.5) / n * resolution
    pts = []
    for iy, ix in zip(*np.nonzero(~occupied), strict=True):
        x0, y0 = origin[0] + ix * resolution, origin[1] + iy * resolution
        r = resolution
        for blocked, xs, ys in (
            (pad[iy, ix + 1], x0 + s, np.full(n, y0)),  # below
            (pad[iy + 2, ix + 1], x0 + s, np.full(n, y0 + r)),  # above
            (pad[iy + 1, ix], np.full(n, x0), y0 + s),  # left
            (pad[iy + 1, ix + 2], np.full(n, x0 + r), y0 + s),  # right
        ):
            if blocked:
                pts.append(np.stack([xs, ys], axis=1))
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def parse_layout(spec: str) -> tuple[str, float]:
    """``name``, ``generated:<seed>`` or ``file[:cell_size]`` -> (layout, cell size)."""
    path, sep, cell = spec.rpartition(":")
    return (path, float(cell)) if sep and Path(path).suffix else (spec, 1.0)


def forensics_seed(seed: int, k: int) -> int:
    """Seed of robot ``k``'s policy in episode ``seed`` (distinct per robot).

    Not the evaluation's ``acodwa_env.policy.agent_seed``: the forensics tables in
    docs/planners_local.md were measured with this simpler derivation and reproduce with it.
    """
    return 1_000 * int(seed) + k


def classify(ev: dict[str, Any]) -> str:
    """The cause of one contact event, from its context (first rule that applies).

    - ``start_in_contact``: the task sampler placed the robot touching a shelf (step 0);
    - ``pushed``: another body moved into a standing robot (robot or worker events), or a robot
      standing in contact with a robot/worker was pushed into a shelf;
    - ``escape:<phase>``: the stall escape commanded the motion (rotate, yield, wait, force);
    - ``brake``: U = ∅ (eq 17), the robot was braking along its arc;
    - ``stop``: the tracker's time-to-collision stop;
    - ``track`` / ``track_turn``: the tracker followed its path (no clearance prediction);
    - ``chose_contact``: the chosen command's rollout predicted a contact (clearance <= 0; the
      eq-15 fallback tier or a dynamic obstacle inside the margin);
    - ``unseen_turn`` / ``unseen_drive``: the chosen command was predicted clear (> 0) but the
      robot touched, while turning (|ω| > 0.3 rad/s, u < 0.3 m/s) or driving: the footprint
      model or the rollout sampling missed the contact.
    """
    standing = abs(ev["measured"][0]) < STANDING[0] and abs(ev["measured"][1]) < STANDING[1]
    if ev["step"] == 0 and ev.get("true_clearance_before", 1.0) <= 0.0:
        return "start_in_contact"
    if ev["kind"] != "static" and ev["mover"] == "other":
        return "pushed"
    if ev["kind"] == "static" and ev["touching_dynamic"] and standing:
        return "pushed"
    mode = ev["mode"]
    if mode.startswith("escape:") or mode in ("brake", "stop"):
        return mode
    if ev["predicted_clearance"] is None:
        return "track_turn" if mode == "turn_in_place" else "track"
    if ev["predicted_clearance"] <= 0.0:
        return "chose_contact"
    v, w = ev["command"]
    return "unseen_turn" if abs(w) > 0.3 and v < 0.3 else "unseen_drive"


#: the columns of one trace row (:func:`_trace_row`)
TRACE_FIELDS = (
    "step", "x", "y", "theta", "v_meas", "w_meas", "mode", "v_cmd", "w_cmd", "n_admissible",
    "goal_distance", "escape", "plans", "nearest_robot",
)  # fmt: skip


def _trace_row(
    step: int, i: int, policy: Any, ob: dict[str, Any], poses: np.ndarray
) -> tuple[Any, ...]:
    """One step of one robot for the stall forensics (the fields of :data:`TRACE_FIELDS`).

    ``nearest_robot`` is the ground-truth centre distance to the nearest other robot (inf alone).
    """
    d = policy.decision
    others = np.delete(poses[:, :2], i, axis=0)
    near = float(np.hypot(*(others - poses[i, :2]).T).min()) if len(others) else math.inf
    local = policy.local  # the DWA's escape mode or the tracker's back-off phase
    escape = local.escape.mode if hasattr(local, "escape") else getattr(local, "phase", None)
    goal = np.asarray(ob["goal"], dtype=np.float64)
    v, w = (float(x) for x in ob["velocity"][:2])
    x, y, th = (round(float(c), 3) for c in poses[i, :3])
    return (
        step, x, y, th, round(v, 3), round(w, 3), d.mode, round(d.v, 3), round(d.w, 3),
        d.n_admissible, round(float(np.hypot(goal[0], goal[1])), 3), escape,
        len(getattr(policy, "plans", [])), round(near, 3),
    )  # fmt: skip


def _approach(p: np.ndarray, v: np.ndarray, q: np.ndarray) -> float:
    """Speed of a body at p with velocity v towards the point q, m/s."""
    d = q - p
    n = float(np.hypot(*d))
    return float(v @ d / n) if n > 1e-9 else 0.0


def run_one(
    policy: str,
    layout: str,
    scenario: str,
    seed: int,
    steps: int,
    n_robots: int,
    n_workers: int,
    min_distance: float,
    overrides: dict[str, Any] | None = None,
    trace: bool = False,
) -> dict[str, Any]:
    """One episode: its contact events with context, and its outcome.

    ``trace``: also return, per robot, one row per step (:data:`TRACE_FIELDS`), for the stall
    forensics (``scripts/stall_forensics.py``).
    """
    name, cell = parse_layout(layout)
    kw: dict[str, Any] = {"layout": name, "cell_size": cell, "max_cycles": steps, "infos": "full"}
    if scenario == "single":
        kw.update(n_robots=1, tasks={"mode": "single", "min_distance": min_distance})
        kw["obstacles"] = {"n_workers": 0}
    elif scenario == "corner":  # the paper's task (configs/env/paper_single.yaml)
        kw.update(n_robots=1, tasks={"starts": [[0.5, 0.5, 0.0]], "goals": [[29.5, 29.5]]})
        kw["obstacles"] = {"n_workers": 0}
    else:
        kw.update(n_robots=n_robots, tasks={"mode": "handling", "min_distance": min_distance})
        kw["obstacles"] = {"n_workers": n_workers, "worker_speed": 0.8}
    env = acodwa_env.parallel_env(**kw)
    obs, infos = env.reset(seed=seed)
    agents = list(env.agents)
    pols: dict[str, Any] = {a: make_policy(policy, **(overrides or {})) for a in agents}
    for k, a in enumerate(agents):
        pols[a].reset(infos[a]["context"], seed=forensics_seed(seed, k))
    u = env.unwrapped if hasattr(env, "unwrapped") else env
    world, grid, spec = u.world, u.layout.grid, u.config.robot
    assert world is not None, "reset the env first"
    origin = (float(grid.origin[0]), float(grid.origin[1]))
    outline = shelf_outline(np.asarray(grid.occupied), grid.resolution, origin)
    hl, hw, dt = spec.length / 2, spec.width / 2, u.config.physics.dt
    index = {a: u.agent_name_mapping[a] for a in agents}
    history: dict[str, deque[tuple[Any, ...]]] = {a: deque(maxlen=HISTORY) for a in agents}
    events: list[dict[str, Any]] = []
    reached = dict.fromkeys(agents, False)
    tasks = dict.fromkeys(agents, 0)
    counts: Counter[str] = Counter()
    touching = {a: False for a in agents}
    rows: dict[int, list[tuple[Any, ...]]] = {index[a]: [] for a in agents}
    for step in range(steps):
        if not env.agents:
            break
        poses0, _ = world.state()
        poses0 = poses0.copy()
        bodies0 = world.bodies(poses0)
        actions = {}
        for a in env.agents:
            actions[a] = pols[a].act(obs[a])
            d = pols[a].decision
            history[a].append((d.mode, d.v, d.w, d.predicted_clearance))
        measured = {a: np.asarray(obs[a]["velocity"], dtype=np.float64) for a in env.agents}
        if trace:
            for a in env.agents:
                rows[index[a]].append(_trace_row(step, index[a], pols[a], obs[a], poses0))
        obs, _, _, _, infos = env.step(actions)
        poses1, _ = world.state()
        for a, info in infos.items():
            tasks[a] = info["tasks_completed"]
            reached[a] = reached[a] or info["reached_goal"]
            for kind, n_ev in info["collisions"].items():
                if not n_ev:
                    continue
                counts[kind] += n_ev
                i = index[a]
                mode, v, w, clear = history[a][-1]
                vel_i = (poses1[i, :2] - poses0[i, :2]) / dt
                ev = {
                    "policy": policy, "layout": Path(name).stem, "seed": seed, "step": step,
                    "robot": i, "kind": kind, "mode": mode, "command": (round(v, 3), round(w, 3)),
                    "measured": tuple(round(float(x), 3) for x in measured[a]),
                    "predicted_clearance": None if clear is None else round(clear, 3),
                    "previous_modes": [h[0] for h in list(history[a])[:-1]],
                    "touching_dynamic": touching[a],
                }  # fmt: skip
                if kind == "static":
                    near = outline[np.hypot(*(outline - poses0[i, :2]).T) < 1.5]
                    gt = rectangle_point_distance(
                        poses0[i : i + 1, 0], poses0[i : i + 1, 1], poses0[i : i + 1, 2],
                        near, hl, hw,
                    )[0] if len(near) else math.inf  # fmt: skip
                    ev["true_clearance_before"] = round(float(gt), 3)
                    ev["mover"] = "self"
                else:  # the other body: the nearest robot / worker (ground truth)
                    own = bodies0[:, 6] == i
                    other = bodies0[:, 6] >= 0 if kind == "robot" else bodies0[:, 6] < 0
                    cand = np.nonzero(other & ~own)[0]
                    j = cand[np.argmin(np.hypot(*(bodies0[cand, :2] - poses0[i, :2]).T))]
                    q = bodies0[j, :2]
                    owner = int(bodies0[j, 6])
                    vel_j = (poses1[owner, :2] - poses0[owner, :2]) / dt if owner >= 0 else (
                        np.asarray(world.bodies(poses1)[j, :2]) - q
                    ) / dt  # fmt: skip
                    a_i = _approach(poses0[i, :2], vel_i, q)
                    a_j = _approach(q, vel_j, poses0[i, :2])
                    ev["mover"] = ("both" if a_j > 0.05 else "self") if a_i > 0.05 else (
                        "other" if a_j > 0.05 else "neither"
                    )  # fmt: skip
                    ev["approach"] = (round(a_i, 2), round(a_j, 2))
                ev["cause"] = classify(ev)
                events.append(ev)
            touching[a] = bool(info["in_contact"]["robot"] or info["in_contact"]["obstacle"])
    env.close()
    return {
        "policy": policy, "layout": Path(name).stem, "scenario": scenario, "seed": seed,
        "robots": len(agents), "events": events, "counts": dict(counts),
        "success": sum(reached.values()) / len(agents), "tasks": sum(tasks.values()),
        "dt": dt, "trace": rows if trace else None,
    }  # fmt: skip


def table(results: list[dict[str, Any]], policies: list[str]) -> str:
    """Markdown tables: events by cause x policy, then per-robot rates and success."""
    causes = Counter(e["cause"] + (" (" + e["kind"] + ")") for r in results for e in r["events"])
    rows = sorted(causes, key=lambda c: -causes[c])
    head = "| cause (kind) | " + " | ".join(policies) + " |"
    lines = [head, "|" + "---|" * (len(policies) + 1)]
    for c in rows:
        n = [sum(1 for r in results if r["policy"] == p for e in r["events"]
                 if e["cause"] + " (" + e["kind"] + ")" == c) for p in policies]  # fmt: skip
        lines.append(f"| {c} | " + " | ".join(str(x) for x in n) + " |")
    lines += [
        "",
        "| policy | episodes | robots | success | tasks | shelf/wall per robot | "
        "robot-robot per robot | worker per robot |",
        "|---|---|---|---|---|---|---|---|",
    ]
    groups = [(p, None) for p in policies]
    layouts = sorted({r["layout"] for r in results})
    if len(layouts) > 1:
        groups += [(p, lay) for p in policies for lay in layouts]
    for p, lay in groups:
        rs = [r for r in results if r["policy"] == p and lay in (None, r["layout"])]
        robots = sum(r["robots"] for r in rs)
        ev: Counter[str] = Counter()
        for r in rs:
            ev.update(r["counts"])
        succ = sum(r["success"] * r["robots"] for r in rs) / max(robots, 1)
        lines.append(
            f"| {p if lay is None else p + ' / ' + lay} | {len(rs)} | {robots} | {succ:.2f} | "
            f"{sum(r['tasks'] for r in rs)} | "
            f"{ev['static'] / robots:.3f} | {ev['robot'] / robots:.3f} | "
            f"{ev['obstacle'] / robots:.3f} |"
        )
    return "\n".join(lines)


def parse_seeds(s: str) -> list[int]:
    """``'0:10'`` (a range) or ``'0,1,2'`` -> the seeds."""
    if ":" in s:
        a, b = s.split(":")
        return list(range(int(a), int(b)))
    return [int(x) for x in s.split(",")]


def run_jobs(fn: Any, jobs: list[tuple], n_jobs: int) -> list[dict[str, Any]]:
    """``fn(*job)`` for every job, on ``n_jobs`` processes when more than one, in job order."""
    if n_jobs > 1:
        with ProcessPoolExecutor(n_jobs) as ex:
            return list(ex.map(fn, *zip(*jobs, strict=True)))
    return [fn(*j) for j in jobs]


def report(
    results: list[dict[str, Any]],
    key: str,
    policies: list[str],
    table_fn: Any,
    *,
    show: bool = False,
    json_path: str | None = None,
    t0: float | None = None,
) -> int:
    """Prints a sweep's table and returns the exit status 0.

    With ``show`` every ``results[i][key]`` item is printed first; with ``t0`` the wall time
    since it after the table; with ``json_path`` the results are written there.
    """
    if show:
        for r in results:
            for item in r[key]:
                print(item)
    print(table_fn(results, [p for p in policies if any(r["policy"] == p for r in results)]))
    if t0 is not None:
        print(f"wall {time.perf_counter() - t0:.0f} s")
    if json_path:
        Path(json_path).write_text(json.dumps(results, indent=1, default=float))
    return 0


def reclassified(path: str, key: str, classify_fn: Any) -> list[dict[str, Any]]:
    """A ``--json`` file's results with every ``key`` item's cause classified again."""
    results = json.loads(Path(path).read_text())
    for r in results:
        for item in r[key]:
            item["cause"] = classify_fn(item)
    return results


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policies", default="aco_dwa,aco_dwa_fixed,astar_dwa,dwa")
    ap.add_argument("--layouts", default="paper_30x30", help="comma list of layout[:cell_size]")
    ap.add_argument("--scenario", choices=("single", "corner", "fleet"), default="single")
    ap.add_argument("--seeds", default="0:10", help="'0:10' or '0,1,2'")
    ap.add_argument("--steps", type=int, default=1200, help="max control steps per episode")
    ap.add_argument("--robots", type=int, default=8, help="fleet size (fleet scenario)")
    ap.add_argument("--workers", type=int, default=2, help="walking workers (fleet scenario)")
    ap.add_argument("--min-distance", type=float, default=10.0, help="task min. distance, m")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", default=None, help="write all events and outcomes here")
    ap.add_argument("--events", action="store_true", help="print every event")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="policy override (dotted key, YAML value)")  # fmt: skip
    ap.add_argument("--load", default=None, help="reclassify and print a --json file instead")
    args = ap.parse_args(argv)
    policies = args.policies.split(",")
    if args.load:
        return report(reclassified(args.load, "events", classify), "events", policies, table)
    over = {k: yaml.safe_load(v) for k, v in (kv.split("=", 1) for kv in args.set)}
    jobs = [
        (p, lay, args.scenario, s, args.steps, args.robots, args.workers, args.min_distance, over)
        for p in policies
        for lay in args.layouts.split(",")
        for s in parse_seeds(args.seeds)
    ]
    t0 = time.perf_counter()
    results = run_jobs(run_one, jobs, args.jobs)
    return report(results, "events", policies, table, show=args.events, json_path=args.json, t0=t0)


if __name__ == "__main__":
    raise SystemExit(main())
