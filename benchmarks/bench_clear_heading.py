"""Times the stall escape's heading search, ``clear_heading``, against its reference.

Run: ``.venv/bin/python benchmarks/bench_clear_heading.py [--poses 100]``. Two sets of calls of
``DynamicWindowController.clear_heading`` (one kernel call per alignment sweep) and
``_clear_heading_reference`` (one evaluator call per sweep heading), the two taken in turn on
each call so that they share the machine's load:

- the calls that the escapes made in the four stall scenes of ``tests/test_stalls.py`` (recorded
  in the closed loop, then replayed on the same controller);
- ``--poses`` random poses beside shelves (centre 0.2-0.6 m from the floor plan, the body at
  most 0.3 m, a third under 5 cm) with random bearings, on the paper site and the tuning
  layouts ``generated:0`` and ``generated:4``, with the ``aco_dwa`` stack's controller.

Every pair of calls must return the same heading (the script stops otherwise). Prints the mean
and median of single calls (wall, ``perf_counter``) and the ratio of the summed times.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

import acodwa_env
from acodwa_env.config import LidarConfig, RobotConfig
from acodwa_env.layouts import load_layout
from acodwa_env.policy import EpisodeContext
from baselines.local_controllers.critics import field_at
from baselines.local_controllers.dwa import DynamicWindowController
from baselines.registry import make_policy

ANGLES = np.linspace(-math.pi, math.pi, 64, endpoint=False)
CORNER = Path(__file__).resolve().parent.parent / "tests" / "layouts" / "corner_turn_12x10.txt"
#: the scenes of tests/test_stalls.py: policy, layout, start, goal, steps, cell size
SCENES: list[tuple[str, str, tuple[float, float, float], tuple[float, float], int, float]] = [
    ("astar_dwa", "generated:0", (21.75, 0.75, 2.736), (28.75, 27.25), 500, 1.0),
    ("aco_dwa", str(CORNER), (8.12, 3.2, 1.2), (7.25, 9.0), 250, 0.5),
    ("aco_dwa", "generated:4", (17.305, 7.176, -0.028), (16.75, 9.25), 300, 0.5),
    ("astar_dwa", "paper_30x30", (23.822, 9.676, 0.056), (23.0, 13.5), 450, 1.0),
]
Call = tuple[DynamicWindowController, tuple[float, float, float], float]


def stall_calls() -> list[Call]:
    """The ``clear_heading`` calls of the stall scenes' escapes (controller, pose, bearing)."""
    calls: list[Call] = []
    for policy, layout, start, goal, steps, cell in SCENES:
        env = acodwa_env.parallel_env(
            layout=layout, cell_size=cell, n_robots=1, max_cycles=steps, infos="full",
            tasks={"starts": [list(start)], "goals": [list(goal)]}, obstacles={"n_workers": 0},
        )  # fmt: skip
        obs, infos = env.reset(seed=0)
        pol: Any = make_policy(policy)
        pol.reset(infos["robot_0"]["context"], seed=0)
        ctrl = pol.local
        search = ctrl.clear_heading

        def record(pose: Any, bearing: float, ctrl: Any = ctrl, search: Any = search) -> Any:
            calls.append((ctrl, (float(pose[0]), float(pose[1]), float(pose[2])), bearing))
            return search(pose, bearing)

        ctrl.clear_heading = record
        while env.agents:
            obs, *_ = env.step({a: pol.act(obs[a]) for a in env.agents})
        env.close()
        del ctrl.clear_heading
    return calls


def shelf_calls(n: int, rng: np.random.Generator) -> list[Call]:
    """``n`` random poses beside shelves per layout, with random bearings."""
    calls: list[Call] = []
    for spec, res in (("paper_30x30", 1.0), ("generated:0", 1.0), ("generated:4", 0.5)):
        ctx = EpisodeContext(
            "robot_0", load_layout(spec, resolution=res), (1.0, 1.0, 0.0), (2.0, 2.0),
            RobotConfig(), LidarConfig(n_rays=64), ANGLES, 0.1, 0.3,
        )  # fmt: skip
        stack: Any = make_policy("aco_dwa")
        d = stack.local
        d.reset(ctx)
        f = d.field
        hi = np.asarray(f.origin) + np.array(f.values.shape[::-1]) * f.resolution
        tight = 0
        k = 0
        while k < n:
            x, y = rng.uniform(f.origin[0], hi[0]), rng.uniform(f.origin[1], hi[1])
            if not 0.2 < float(field_at(f, np.array(x), np.array(y))) < 0.6:
                continue
            th = rng.uniform(-math.pi, math.pi)
            b = d._body_clearance((x, y, th))
            if (-0.02 <= b < 0.05 and tight < n // 3) or (
                0.05 <= b < 0.3 and k - tight < n - n // 3
            ):
                calls.append((d, (x, y, th), th + rng.uniform(-math.pi, math.pi)))
                tight += b < 0.05
                k += 1
    return calls


def compare(name: str, calls: list[Call]) -> None:
    """Times both searches on each call, in turn, and checks that they agree."""
    t_new: list[float] = []
    t_ref: list[float] = []
    for d, pose, bearing in calls:
        t0 = time.perf_counter()
        a = d.clear_heading(pose, bearing)
        t1 = time.perf_counter()
        b = d._clear_heading_reference(pose, bearing)
        t2 = time.perf_counter()
        if a != b:
            raise SystemExit(f"{name}: {pose} bearing {bearing}: {a} != {b}")
        t_new.append(t1 - t0)
        t_ref.append(t2 - t1)
    ms = {k: (1e3 * statistics.mean(t), 1e3 * statistics.median(t))
          for k, t in (("new", t_new), ("ref", t_ref))}  # fmt: skip
    print(
        f"{name}: {len(calls)} calls, all equal; clear_heading mean {ms['new'][0]:.3f} ms"
        f" (median {ms['new'][1]:.3f}), reference mean {ms['ref'][0]:.3f} ms"
        f" (median {ms['ref'][1]:.3f}); ratio {sum(t_ref) / sum(t_new):.1f}x"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=100, help="random poses per layout")
    args = ap.parse_args()
    calls = stall_calls()
    for d, pose, bearing in calls[:2]:  # warm-up (the kernels are compiled or loaded by now)
        d.clear_heading(pose, bearing)
        d._clear_heading_reference(pose, bearing)
    compare("stall scenes (tests/test_stalls.py)", calls)
    compare("poses beside shelves", shelf_calls(args.poses, np.random.default_rng(0)))


if __name__ == "__main__":
    main()
