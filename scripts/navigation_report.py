"""The navigation suite's acceptance table from a run of configs/experiments/navigation.yaml.

Usage::

    python scripts/navigation_report.py results/navigation

Every number comes from the run folder's ``results.csv`` (one row per robot and episode). Prints,
as Markdown:

- one robot, per stack and map kind (generated layouts, the paper site, the MovingAI maps) and
  over all: tasks, success, the share of episodes without a shelf/wall event, and the longest
  stall (``longest_stall``, docs/algorithms.md §4);
- fleets, per stack and scenario: robots, success, shelf/wall, robot-robot and worker events per
  robot, and the longest stall;
- the checks of docs/planners_local.md ("The navigation suite"), each held by every stack but
  plain ``dwa`` (reported, not held to them): one robot, success >= 0.99 and no shelf/wall
  event in >= 99 % of episodes; fleets, success >= 0.95; the DWA stacks' shelf/wall events
  <= 0.02 and robot-robot events <= 0.05 per robot; no stall over 20 s.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

from baselines.evaluation.recorder import read_csv_rows

#: stacks the checks hold; plain dwa is reported only
HELD = ("aco_dwa", "aco_dwa_fixed", "astar_dwa", "aco", "ga")
#: the stacks whose local planner is a DWA (the fleet contact checks are theirs)
DWA_STACKS = ("aco_dwa", "aco_dwa_fixed", "astar_dwa")


def map_kind(scenario: str) -> str:
    """``generated``, ``paper`` or ``movingai`` from a scenario name of the suite."""
    if scenario.startswith("gen"):
        return "generated"
    return "paper" if scenario.startswith("paper") else "movingai"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("folder", type=Path)
    args = p.parse_args(argv)
    rows = [r for r in read_csv_rows(args.folder / "results.csv") if r["status"] == "ok"]
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    single = [r for r in rows if int(r["n_robots"]) == 1]
    fleet = [r for r in rows if int(r["n_robots"]) > 1]
    checks: list[tuple[str, str, bool]] = []

    print("One robot:\n")
    head = ("stack", "maps", "tasks", "success", "episodes without a shelf/wall event")
    print("| " + " | ".join(head) + " | longest stall, s |")
    print("|---|---|---|---|---|---|")
    for pol in policies:
        mine = [r for r in single if r["policy"] == pol]
        groups: dict[str, list[dict[str, str]]] = defaultdict(list)
        for r in mine:
            groups[map_kind(r["scenario"])].append(r)
        for name, part in [*sorted(groups.items()), ("all", mine)]:
            if not part:
                continue
            success = sum(int(r["success"]) for r in part) / len(part)
            clean = sum(int(r["collisions_static"]) == 0 for r in part) / len(part)
            stall = max(float(r["longest_stall"]) for r in part)
            print(f"| {pol} | {name} | {len(part)} | {success:.3f} | {clean:.3f} | {stall:.1f} |")
            if name == "all" and pol in HELD:
                checks.append((pol, f"one robot: success {success:.3f} >= 0.99", success >= 0.99))
                checks.append(
                    (pol, f"one robot: {clean:.3f} of episodes without a shelf event >= 0.99",
                     clean >= 0.99)
                )  # fmt: skip

    print("\nFleets (per robot):\n")
    print(
        "| stack | scenario | robots | success | shelf/wall | robot-robot | worker "
        "| longest stall, s | robots stalled > 20 s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for pol in policies:
        mine = [r for r in fleet if r["policy"] == pol]
        by: dict[str, list[dict[str, str]]] = defaultdict(list)
        for r in mine:
            by[r["scenario"]].append(r)
        for sc, part in [*sorted(by.items()), ("all", mine)]:
            if not part:
                continue
            n = len(part)
            success = sum(int(r["success"]) for r in part) / n
            shelf = sum(int(r["collisions_static"]) for r in part) / n
            robot = sum(int(r["collisions_robot"]) for r in part) / n
            worker = sum(int(r["collisions_obstacle"]) for r in part) / n
            stalls = [float(r["longest_stall"]) for r in part]
            over = sum(s > 20.0 for s in stalls)
            print(
                f"| {pol} | {sc} | {n} | {success:.3f} | {shelf:.3f} | {robot:.3f} | "
                f"{worker:.3f} | {max(stalls):.1f} | {over} |"
            )
            if sc != "all" or pol not in HELD:
                continue
            checks.append((pol, f"fleets: success {success:.3f} >= 0.95", success >= 0.95))
            checks.append((pol, f"fleets: longest stall {max(stalls):.1f} s <= 20", over == 0))
            if pol in DWA_STACKS:
                checks.append((pol, f"fleets: shelf/wall {shelf:.3f} <= 0.02", shelf <= 0.02))
                checks.append((pol, f"fleets: robot-robot {robot:.3f} <= 0.05", robot <= 0.05))

    print("\nChecks (plain dwa is reported, not held to them):\n")
    for pol, text, ok in checks:
        print(f"- {pol}: {text}: **{'met' if ok else 'not met'}**")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
