"""Multi-robot collision probe: where and why do the navigation policies touch each other?

Runs N robots in the paper layout's handling mode (``configs/env/paper_multi.yaml`` with
overrides) for a fixed number of steps over several seeds, with the evaluation runner's per-agent
policy seeds, and reports per policy and fleet size:

- events by kind: robot-robot (per unordered pair; the env's per-robot count is twice this),
  static (shelf/wall) and worker;
- contact time (pair-seconds in contact, from the env's ``in_contact`` flags);
- the ground-truth robot-robot clearance distribution (per robot-step, nearest other robot);
- tasks done and mean decision time per robot-step;
- the situation of each robot-robot event, from the ground truth 0.5 s before the contact
  (relative heading, speeds, location): ``head_on`` (headings > 135° apart, both moving),
  ``overtake`` (< 45°, both moving: rear-end / following), ``crossing`` (otherwise, both moving),
  ``into_standing`` (one robot standing: parked, waiting or blocked), ``both_slow``; and whether
  the contact point is at an aisle ``junction`` or in an ``aisle``;
- worker events split into ``pushed_by_worker`` (robot standing) and ``robot_into_worker``;
- flicker: every contact ``begin`` is logged through wrapped pymunk callbacks (the env's own
  tracker is called unchanged), so the probe reports suppressed begins (within the 0.2 s
  debounce), the separation gap before each counted event and each event's contact duration.
  Counted events that follow a separation of < 1 s of the same pair are "re-contacts".

The ground truth is used only here, for diagnosis; the policies see what the runner gives them.

Usage::

    .venv/bin/python scripts/multi_robot_probe.py --policies aco_dwa,aco_dwa_fixed,astar_dwa \
        --robots 4,8 --seeds 0:5 --steps 600 --jobs 2 --json probe.json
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
from acodwa_env.policy import agent_seed  # noqa: E402
from acodwa_env.sim.contacts import KINDS  # noqa: E402
from acodwa_env.sim.robot import OBSTACLE, ROBOT, SHELF, WALL  # noqa: E402
from baselines.local_controllers.critics import rectangle_point_distance  # noqa: E402
from baselines.registry import make_policy  # noqa: E402

ENV = ROOT / "configs" / "env" / "paper_multi.yaml"


def _outline(x: float, y: float, th: float, hl: float, hw: float, k: int = 6) -> np.ndarray:
    s = np.linspace(-1.0, 1.0, k)
    local = np.concatenate(
        [np.stack([s * hl, np.full(k, hw)], 1), np.stack([s * hl, np.full(k, -hw)], 1),
         np.stack([np.full(k, hl), s * hw], 1), np.stack([np.full(k, -hl), s * hw], 1)]
    )  # fmt: skip
    c, sn = math.cos(th), math.sin(th)
    return np.array([x, y]) + local @ np.array([[c, sn], [-sn, c]])


def pair_clearance(p: np.ndarray, q: np.ndarray, hl: float, hw: float) -> float:
    """Approximate rectangle-rectangle distance (outline samples both ways), m."""
    out_p = _outline(float(p[0]), float(p[1]), float(p[2]), hl, hw)
    out_q = _outline(float(q[0]), float(q[1]), float(q[2]), hl, hw)
    a = rectangle_point_distance(
        np.array([p[0]]), np.array([p[1]]), np.array([p[2]]), out_q, hl, hw
    )[0]
    b = rectangle_point_distance(
        np.array([q[0]]), np.array([q[1]]), np.array([q[2]]), out_p, hl, hw
    )[0]
    return float(min(a, b))


def _junction(occ: np.ndarray, x: float, y: float) -> bool:
    """A cell with free runs of >= 5 cells both along x and along y (aisles crossing)."""
    h, w = occ.shape
    cx, cy = math.floor(x), math.floor(y)

    def run(dx: int, dy: int) -> int:
        n = 0
        for k in range(1, 4):
            i, j = cx + k * dx, cy + k * dy
            if not (0 <= i < w and 0 <= j < h) or occ[j, i]:
                break
            n += 1
        return n

    return run(1, 0) + run(-1, 0) >= 4 and run(0, 1) + run(0, -1) >= 4


def classify(prev: dict[str, Any], i: int, j: int) -> str:
    """Situation of a robot-robot contact from the state 0.5 s before it."""
    vi, vj = abs(prev["vel"][i, 0]), abs(prev["vel"][j, 0])
    if max(vi, vj) < 0.1:
        return "both_slow"
    if min(vi, vj) < 0.1:
        return "into_standing"
    dpsi = abs(math.remainder(prev["poses"][i, 2] - prev["poses"][j, 2], 2 * math.pi))
    if dpsi > math.radians(135):
        return "head_on"
    if dpsi < math.radians(45):
        return "overtake"
    return "crossing"


CROSSING = {  # tests/test_navigation_policy.py::_drive, four robots corner to corner
    "starts": [(0.5, 0.5, 0.0), (29.5, 29.5, 3.14), (0.5, 29.5, 0.0), (29.5, 0.5, 3.14)],
    "goals": [(29.5, 29.5), (0.5, 0.5), (29.5, 0.5), (0.5, 29.5)],
}


def run_one(
    policy: str,
    n_robots: int,
    n_workers: int,
    seed: int,
    steps: int,
    crossing: bool = False,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    if crossing:  # the corner-to-corner crossing, single mode, no workers
        env = acodwa_env.parallel_env(n_robots=4, max_cycles=steps, tasks=CROSSING)
        n_robots, n_workers = 4, 0
    else:
        env = acodwa_env.parallel_env(
            str(ENV), n_robots=n_robots, max_cycles=steps,
            tasks={"mode": "handling"}, obstacles={"n_workers": n_workers},
        )  # fmt: skip
    obs, infos = env.reset(seed=seed)
    agents = list(env.agents)
    pols: dict[str, Any] = {a: make_policy(policy, **(overrides or {})) for a in agents}
    for k, a in enumerate(agents):
        pols[a].reset(env.episode_context(a), seed=agent_seed(seed, k))
    u = env.unwrapped if hasattr(env, "unwrapped") else env
    world = u.world
    assert world is not None, "reset the env first"
    tracker = world.contacts
    # (begin|sep, time, key, counted, other shape's collision type, robot)
    log: list[tuple[str, float, Any, bool, int, int]] = []

    def _who(arb):
        a, b = arb.shapes
        if tracker.robot_of_shape.get(a) is None:
            a, b = b, a
        return b.collision_type, tracker.robot_of_shape[a]

    def begin(arb, space, data):
        before = int(tracker.totals.sum())
        tracker._begin(arb, space, data)
        key = tracker._members(arb)[1]
        log.append(("begin", tracker.time, key, int(tracker.totals.sum()) > before, *_who(arb)))

    def separate(arb, space, data):
        tracker._separate(arb, space, data)
        log.append(("sep", tracker.time, tracker._members(arb)[1], False, *_who(arb)))

    for other in (ROBOT, SHELF, WALL, OBSTACLE):
        world.space.on_collision(ROBOT, other, begin=begin, separate=separate)
    occ = np.asarray(u.layout.grid.occupied)
    spec = u.config.robot
    hl, hw = spec.length / 2, spec.width / 2
    dt = u.config.physics.dt
    history: deque[dict[str, Any]] = deque(maxlen=6)
    rr_events: list[dict[str, Any]] = []
    obstacle_events: Counter[str] = Counter()
    static_events: Counter[str] = Counter()
    contact_time: dict[str, float] = {}
    clear = []
    act_times = []
    tasks = dict.fromkeys(agents, 0)
    for _ in range(steps):
        if not env.agents:
            break
        poses, vel = world.state()
        history.append({"poses": poses.copy(), "vel": vel.copy(), "time": world.time})
        t0 = time.perf_counter()
        actions = {a: pols[a].act(obs[a]) for a in env.agents}
        act_times.append((time.perf_counter() - t0) / max(len(actions), 1))
        n_log = len(log)
        obs, _, _, _, infos = env.step(actions)
        poses, vel = world.state()
        prev = history[0]
        # --- robot-robot clearance per robot (ground truth)
        for i in range(n_robots):
            d = [
                pair_clearance(poses[i], poses[j], hl, hw)
                for j in range(n_robots)
                if j != i and math.hypot(*(poses[i, :2] - poses[j, :2])) < 2.5
            ]
            clear.append(min(d) if d else 2.0)
        for a, info in infos.items():
            tasks[a] = info["tasks_completed"]
            for kind in KINDS:
                on = info[f"in_contact_{kind}"]
                share = dt * (0.5 if kind == "robot" else 1.0) * bool(on)
                contact_time[kind] = contact_time.get(kind, 0.0) + share
        for kind, t_ev, key, counted, other, i in log[n_log:]:
            if kind != "begin" or not counted:
                continue
            if other == ROBOT:
                i, j = key
                mid = 0.5 * (poses[i, :2] + poses[j, :2])
                dec = {r: pols[f"robot_{r}"].decision for r in (i, j)}
                rr_events.append({
                    "seed": seed, "time": round(t_ev, 3), "pair": [i, j],
                    "situation": classify(prev, i, j),
                    "place": "junction" if _junction(occ, *mid) else "aisle",
                    "speeds_before": [round(float(prev["vel"][r, 0]), 2) for r in (i, j)],
                    "rel_heading_deg": round(math.degrees(abs(math.remainder(
                        prev["poses"][i, 2] - prev["poses"][j, 2], 2 * math.pi))), 1),
                    "recovery": [None if dec[r] is None else dec[r].recovery for r in (i, j)],
                    "cmd_v": [None if dec[r] is None else round(dec[r].v, 2) for r in (i, j)],
                })  # fmt: skip
            else:
                v_i = abs(float(prev["vel"][i, 0]))
                if other == OBSTACLE:
                    obstacle_events["pushed_by_worker" if v_i < 0.1 else "robot_into_worker"] += 1
                else:
                    pushed = infos[f"robot_{i}"]["in_contact_robot"]
                    d_i = pols[f"robot_{i}"].decision
                    mode = "none" if d_i is None or d_i.recovery is None else d_i.recovery
                    static_events[("pushed_by_robot" if pushed else (
                        "standing" if v_i < 0.1 else "driving")) + "/" + mode] += 1  # fmt: skip
    env.close()
    # flicker analysis on the full log
    last_sep: dict[Any, float] = {}
    open_begin: dict[Any, float] = {}
    counted_gap, suppressed, durations = [], 0, []
    cur_event_start: dict[Any, float] = {}
    for kind, t_ev, key, counted, other, _ in log:
        if other != ROBOT:
            continue
        if kind == "begin":
            if counted:
                gap = t_ev - last_sep[key] if key in last_sep else math.inf
                counted_gap.append(gap)
                if key in cur_event_start and key in last_sep:
                    durations.append(last_sep[key] - cur_event_start[key])
                cur_event_start[key] = t_ev
            elif key not in open_begin:
                suppressed += 1 if key in last_sep and t_ev - last_sep[key] < 0.2 else 0
            open_begin[key] = t_ev
        else:
            last_sep[key] = t_ev
            open_begin.pop(key, None)
    for key, t0 in cur_event_start.items():
        if key in last_sep and last_sep[key] >= t0:
            durations.append(last_sep[key] - t0)
    total_obstacle = sum(obstacle_events.values())
    total_static = sum(static_events.values())
    return {
        "policy": policy, "n_robots": n_robots, "n_workers": n_workers, "seed": seed,
        "rr_events": rr_events, "n_rr": len(rr_events), "n_static": total_static,
        "n_worker": total_obstacle, "static_kinds": dict(static_events),
        "worker_kinds": dict(obstacle_events), "contact_time": dict(contact_time),
        "clearance": np.asarray(clear, dtype=np.float32).tolist(), "tasks": sum(tasks.values()),
        "act_ms": 1e3 * float(np.mean(act_times)) if act_times else None,
        "gaps": counted_gap, "suppressed_begins": suppressed, "durations": durations,
    }  # fmt: skip


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    ev = [e for r in runs for e in r["rr_events"]]
    clear = np.concatenate([np.asarray(r["clearance"]) for r in runs])
    gaps = np.asarray([g for r in runs for g in r["gaps"]])
    dur = np.asarray([d for r in runs for d in r["durations"]])
    ct: Counter[str] = Counter()
    for r in runs:
        ct.update(r["contact_time"])
    return {
        "seeds": len(runs),
        "rr_pair_events": len(ev),
        "rr_per_seed": [r["n_rr"] for r in runs],
        "static_events": sum(r["n_static"] for r in runs),
        "worker_events": sum(r["n_worker"] for r in runs),
        "rr_contact_s": round(ct["robot"], 1),
        "static_contact_s": round(ct["static"], 1),
        "worker_contact_s": round(ct["obstacle"], 1),
        "clear_p1": round(float(np.percentile(clear, 1)), 3),
        "clear_p5": round(float(np.percentile(clear, 5)), 3),
        "frac_below_0.05": round(float((clear < 0.05).mean()), 4),
        "frac_below_0.15": round(float((clear < 0.15).mean()), 4),
        "tasks": sum(r["tasks"] for r in runs),
        "act_ms": round(float(np.mean([r["act_ms"] for r in runs])), 2),
        "situations": dict(Counter(e["situation"] for e in ev)),
        "places": dict(Counter(e["place"] for e in ev)),
        "recovery_at_event": dict(Counter(str(e["recovery"]) for e in ev).most_common(4)),
        "static_kinds": dict(sum((Counter(r["static_kinds"]) for r in runs), Counter())),
        "worker_kinds": dict(sum((Counter(r["worker_kinds"]) for r in runs), Counter())),
        "recontact_lt_1s": int(((gaps < 1.0) & np.isfinite(gaps)).sum()),
        "first_contact_of_pair_or_gap_ge_1s": int((~((gaps < 1.0) & np.isfinite(gaps))).sum()),
        "suppressed_begins": sum(r["suppressed_begins"] for r in runs),
        "median_event_duration_s": round(float(np.median(dur)), 2) if dur.size else None,
    }


def _parse_seeds(s: str) -> list[int]:
    if ":" in s:
        a, b = s.split(":")
        return list(range(int(a), int(b)))
    return [int(x) for x in s.split(",")]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policies", default="aco_dwa,aco_dwa_fixed,astar_dwa")
    ap.add_argument("--robots", default="4,8", help="fleet sizes, e.g. 4,8")
    ap.add_argument("--workers", default="2,4", help="walking workers per fleet size")
    ap.add_argument("--seeds", default="0:5", help="'0:5' or '0,1,2'")
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", default=None, help="write summaries and all events here")
    ap.add_argument("--events", action="store_true", help="print every robot-robot event")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="policy override (dotted key, YAML value), e.g. local_controller.params.dynamic_ttc=1",
    )
    ap.add_argument(
        "--crossing", action="store_true",
        help="the 4-robot corner-to-corner crossing (single mode, no workers) instead",
    )  # fmt: skip
    args = ap.parse_args(argv)
    robots = [4] if args.crossing else [int(x) for x in args.robots.split(",")]
    workers = [int(x) for x in args.workers.split(",")]
    if len(workers) == 1 or args.crossing:
        workers = workers[:1] * len(robots)
    if len(workers) != len(robots):
        ap.error(
            f"--workers {args.workers} gives {len(workers)} counts for {len(robots)} fleet "
            f"sizes (--robots {args.robots}): give one count, or one per fleet size"
        )
    seeds = _parse_seeds(args.seeds)
    over = {k: yaml.safe_load(v) for k, v in (kv.split("=", 1) for kv in args.set)}
    jobs = [
        (p, n, w, s, args.steps, args.crossing, over)
        for p in args.policies.split(",")
        for n, w in zip(robots, workers, strict=True)
        for s in seeds
    ]
    t0 = time.perf_counter()
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as ex:
            results = list(ex.map(run_one, *zip(*jobs, strict=True)))
    else:
        results = [run_one(*j) for j in jobs]
    out: dict[str, Any] = {"args": vars(args), "summaries": {}, "events": {}}
    for p in args.policies.split(","):
        for n in robots:
            runs = [r for r in results if r["policy"] == p and r["n_robots"] == n]
            key = f"{p}/{n}"
            out["summaries"][key] = summarise(runs)
            out["events"][key] = [e for r in runs for e in r["rr_events"]]
            print(f"== {key} robots ({runs[0]['n_workers']} workers, {len(runs)} seeds, "
                  f"{args.steps} steps)")  # fmt: skip
            for k, v in out["summaries"][key].items():
                print(f"   {k}: {v}")
            if args.events:
                for e in out["events"][key]:
                    print("     ", e)
    print(f"wall {time.perf_counter() - t0:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
