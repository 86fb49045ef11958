r"""Dependency-wait forensics of the coordinated fleet: every long wait, on whom, and why.

Runs ``fleet_prioritized`` on scenarios of a fleet experiment file (``configs/experiments/
fleet.yaml``) with a per-step trace of every robot: its phase (``FleetPolicy.phase``) and whom
its refused claim waits on (``FleetPolicy.waiting_on``: a robot, or ``blocked`` for a cell it
reported blocked by a worker). For every wait longer than ``--min-wait`` seconds it prints the
chain of robots waited on at the wait's last step, and for each link the phases it spent the
wait in, so that the head of the chain (the robot that does not move) and its reason show.

Usage (tuning seeds only, docs/evaluation.md)::

    .venv/bin/python scripts/fleet_waits.py configs/experiments/fleet.yaml \
        --scenarios handling8,handling16 --seeds 0-9 --min-wait 20
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import acodwa_env  # noqa: E402
from acodwa_env.errors import TaskError  # noqa: E402
from acodwa_env.policy import agent_seed  # noqa: E402
from baselines.evaluation.experiment import load_experiment, scenario_configs  # noqa: E402
from baselines.fleet.policy import FleetPolicy  # noqa: E402
from baselines.fleet.prioritized import BLOCKED  # noqa: E402
from baselines.registry import make_policy  # noqa: E402


def parse_range(text: str) -> list[int]:
    """``"0-9"``, ``"3,5,7"`` or ``"0-4,9"`` -> the seeds."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def trace_episode(config: Any, seed: int) -> tuple[dict[int, list[tuple[str, Any, int]]], dict]:
    """Runs one episode; per robot id, per step: (phase, waiting_on, wait so far). A summary."""
    env = acodwa_env.parallel_env(config)
    obs, _ = env.reset(seed=seed)
    agents = list(env.agents)
    pols: dict[str, FleetPolicy] = {}
    for a in agents:
        pol = make_policy("fleet_prioritized")
        assert isinstance(pol, FleetPolicy), "fleet_prioritized builds a FleetPolicy"
        pols[a] = pol
    for i, a in enumerate(agents):
        pols[a].reset(env.unwrapped.episode_context(a), seed=agent_seed(seed, i))
    trace: dict[int, list[tuple[str, Any, int]]] = {pols[a].robot: [] for a in agents}
    robot_events = static_events = worker_events = 0
    done: dict[str, int] = {}  # goals reached per robot (a robot that arrives may leave)
    while env.agents:
        actions = {a: pols[a].act(obs[a]) for a in env.agents}
        for a in agents:
            p = pols[a]
            here = a in env.agents
            on = p.waiting_on if here else None
            trace[p.robot].append((p.phase if here else "done", on, p._wait_run if here else 0))
        obs, _, _, _, infos = env.step(actions)
        robot_events += sum(int(i["collisions_robot"]) for i in infos.values())
        static_events += sum(int(i["collisions_static"]) for i in infos.values())
        worker_events += sum(int(i["collisions_obstacle"]) for i in infos.values())
        done.update((a, int(i["tasks_completed"])) for a, i in infos.items())
    env.close()
    longest = max(p.longest_wait for p in pols.values())
    summary = {"robot_events": robot_events, "static_events": static_events}
    summary["tasks"] = sum(done.values())
    summary["worker_events"] = worker_events
    summary["longest_wait_steps"] = longest
    return trace, summary


def long_waits(trace: dict[int, list[tuple[str, Any, int]]], min_steps: int) -> list[tuple]:
    """(robot, first step, last step, steps) of every dependency wait of ``min_steps`` or more.

    A wait is counted as the policy counts it (``FleetPolicy.longest_wait``): from the stop
    until the refused cell is granted.
    """
    out = []
    for r, rows in trace.items():
        start, longest = None, 0
        for t, (_, _, run) in enumerate([*rows, ("end", None, 0)]):
            if run and start is None:
                start = t
            longest = max(longest, run)
            if not run and start is not None:
                if longest >= min_steps:
                    out.append((r, start, t - 1, longest))
                start, longest = None, 0
    return out


def chain(trace: dict[int, list[tuple[str, Any, int]]], robot: int, t: int) -> list[Any]:
    """The robots waited on at step ``t``, from ``robot`` to the head (no repeats)."""
    out: list[Any] = [robot]
    while True:
        on = trace[out[-1]][t][1]
        if on is None or on in out:
            if on in out:
                out.append(f"cycle->{on}")
            return out
        out.append("blocked" if on == BLOCKED else on)
        if on == BLOCKED:
            return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("experiment", type=Path)
    p.add_argument("--scenarios", default=None, help="comma-separated (default: all)")
    p.add_argument("--seeds", default="0-9")
    p.add_argument("--min-wait", type=float, default=20.0, help="seconds")
    args = p.parse_args(argv)
    exp, path = load_experiment(args.experiment)
    configs = scenario_configs(exp, path)
    names = args.scenarios.split(",") if args.scenarios else list(configs)
    for name in names:
        cfg = configs[name]
        dt = cfg.physics.dt
        for seed in parse_range(args.seeds):
            try:
                trace, summary = trace_episode(cfg, seed)
            except TaskError as exc:  # the env could not place the episode's tasks
                print(f"{name} seed {seed}: did not start: {exc}", flush=True)
                continue
            print(
                f"{name} seed {seed}: longest wait {summary['longest_wait_steps'] * dt:.1f} s, "
                f"robot-robot {summary['robot_events']}, static {summary['static_events']}, "
                f"worker {summary['worker_events']}, "
                f"tasks {summary['tasks']}",
                flush=True,
            )
            for r, t0, t1, steps in long_waits(trace, round(args.min_wait / dt)):
                links = chain(trace, r, t1)
                span = f"t {t0 * dt:.1f}-{t1 * dt:.1f}"
                print(f"  robot {r} waited {steps * dt:.1f} s ({span})")
                mid = (t0 + t1) // 2
                print(f"    chain at end: {links}; at middle: {chain(trace, r, mid)}")
                for k in links[1:]:
                    if isinstance(k, int):
                        phases = Counter(trace[k][t][0] for t in range(t0, t1 + 1))
                        print(f"    robot {k}: {dict(phases.most_common(4))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
