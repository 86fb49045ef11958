"""Physics stress run: many robots and moving workers under random full-speed actions.

Drives ``n_robots`` robots on the paper layout with piecewise-constant random actions biased to
full speed (so robots ram shelves, walls, workers and each other at 2 m/s), for ``steps`` control
steps, resetting whenever every robot has finished. After every step it checks:

* no robot centre (and no worker/cart centre) lies in an occupied cell;
* ``infos[agent]["min_clearance"]`` never falls below -5 cm (the pass criterion: penetration
  into a shelf, wall, robot or obstacle < 5 cm);
* the exact overlap of each robot with shelves/walls, robots and obstacles (pymunk's contact
  depth, analytic for circles) is recorded as a second measure: its maximum by kind and the
  number of robot-steps deeper than 5 cm into a shelf or wall (a transient of one or two
  control steps when a robot hits a shelf at full speed, see docs/reliability.md);
* no robot centre is outside the map, and no footprint corner more than 10 cm outside it;
* every observation, reward, numeric info and ``env.state()`` value is finite.

Run::

    .venv/bin/python scripts/stress_physics.py --robots 16 --steps 20000
    .venv/bin/python scripts/stress_physics.py --robots 64 --steps 2000

It prints one JSON report and exits with status 1 when a check failed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pymunk

import acodwa_env
from acodwa_env.config import PhysicsConfig
from acodwa_env.sim.contacts import KINDS
from acodwa_env.sim.robot import OBSTACLE, ROBOT, SHELF, WALL

DEFAULT_SUBSTEPS: int = PhysicsConfig().substeps

PENETRATION_LIMIT = 0.05  # m: how deep a robot may sink into a shelf (min_clearance > -5 cm)
_KIND_COLUMN = {SHELF: 0, WALL: 0, ROBOT: 1, OBSTACLE: 2}
CORNER_LIMIT = 0.10  # m: a footprint corner this far outside the map counts as leaving it


@dataclass
class StressReport:
    """What one stress run measured.

    Attributes:
        n_robots: robots in the run.
        n_workers: walking workers.
        n_carts: pushed carts.
        steps: control steps executed.
        resets: episodes started (the first reset included).
        robot_steps: robot-steps checked (live and parked robots).
        worst_penetration_pymunk: deepest robot/static contact reported by pymunk, m (>= 0).
        worst_clearance_info: lowest ``min_clearance`` seen in the infos, m (negative = overlap).
        pymunk_steps_over_limit: robot-steps whose pymunk static depth exceeded 5 cm.
        clearance_steps_over_limit: robot-steps whose ``min_clearance`` was below -5 cm.
        worst_overlap_by_kind: deepest pymunk overlap of a robot with static shapes, robots and
            obstacles, m.
        incidents: the first steps where ``min_clearance`` < -5 cm: step, robot, in_contact
            flags and pymunk overlaps by kind.
        worst_corner_outside: furthest a footprint corner got outside the map, m (0 = never).
        robot_in_shelf: robot-steps whose centre was in an occupied cell.
        obstacle_in_shelf: obstacle-steps whose centre was in an occupied cell.
        out_of_map: robot-steps with the centre outside the map or a corner > 10 cm outside.
        nonfinite: steps with a NaN/inf in observations, rewards, infos or state.
        collisions: summed collision events by kind over the run.
        tasks_completed: goals reached (handling mode) over the run.
        max_speed: highest measured body speed of a robot, m/s.
        wall_s: wall-clock time of the run, s.
        errors: exception messages (the run stops at the first).
    """

    n_robots: int
    n_workers: int
    n_carts: int
    steps: int = 0
    resets: int = 0
    robot_steps: int = 0
    worst_penetration_pymunk: float = 0.0
    worst_clearance_info: float = math.inf
    pymunk_steps_over_limit: int = 0
    clearance_steps_over_limit: int = 0
    worst_corner_outside: float = 0.0
    worst_overlap_by_kind: dict[str, float] = field(
        default_factory=lambda: {"static": 0.0, "robot": 0.0, "obstacle": 0.0}
    )
    incidents: list[dict[str, Any]] = field(default_factory=list)
    robot_in_shelf: int = 0
    obstacle_in_shelf: int = 0
    out_of_map: int = 0
    nonfinite: int = 0
    collisions: dict[str, int] = field(default_factory=lambda: {"robot": 0, "static": 0,
                                                                 "obstacle": 0})  # fmt: skip
    tasks_completed: int = 0
    max_speed: float = 0.0
    wall_s: float = 0.0
    errors: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether every check held."""
        return (
            not self.errors
            and self.robot_in_shelf == 0
            and self.obstacle_in_shelf == 0
            and self.out_of_map == 0
            and self.nonfinite == 0
            and self.worst_clearance_info > -PENETRATION_LIMIT
        )


class FullSpeedActions:
    """Piecewise-constant random actions, mostly at full linear speed.

    Each robot keeps its action for a geometric number of steps (mean ``hold`` steps), then
    draws a new one: ``a0 = 1`` (v_max) with probability 0.7, else uniform; ``a1`` one of
    {-1, 0, 1} with probability 0.5, else uniform.

    Args:
        n: number of robots.
        rng: the random stream.
        hold: mean number of steps an action is held.
    """

    def __init__(self, n: int, rng: np.random.Generator, hold: float = 15.0) -> None:
        self.rng = rng
        self.p_new = 1.0 / hold
        self.current = self._draw(n)

    def _draw(self, n: int) -> np.ndarray:
        rng = self.rng
        a0 = np.where(rng.random(n) < 0.7, 1.0, rng.uniform(-1, 1, n))
        a1 = np.where(rng.random(n) < 0.5, rng.choice([-1.0, 0.0, 1.0], n), rng.uniform(-1, 1, n))
        return np.column_stack([a0, a1]).astype(np.float32)

    def __call__(self) -> np.ndarray:
        """The (n, 2) actions of this step."""
        redraw = self.rng.random(len(self.current)) < self.p_new
        if redraw.any():
            self.current[redraw] = self._draw(int(redraw.sum()))
        return self.current


def _finite(value: Any) -> bool:
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, (bool, np.bool_, str)) or value is None:
        return True
    if isinstance(value, (int, float, np.number, np.ndarray, list, tuple)):
        arr = np.asarray(value)
        return arr.dtype.kind not in "fc" or bool(np.isfinite(arr).all())
    return True  # other objects (the EpisodeContext) are not numbers


def _box_distance(px: float, py: float, pose: np.ndarray, hl: float, hw: float) -> float:
    """Signed distance of a point to an oriented box (negative inside), m."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = px - pose[0], py - pose[1]
    lx = abs(dx * c + dy * s) - hl
    ly = abs(-dx * s + dy * c) - hw
    return math.hypot(max(lx, 0.0), max(ly, 0.0)) + min(max(lx, ly), 0.0)


def penetration(env: Any) -> np.ndarray:
    """Deepest overlap (m, >= 0) of each robot shape, by what it overlaps.

    Polygon pairs use pymunk's contact depth (``space.shape_query``). A robot against a circle
    (worker) is measured analytically, because pymunk 7.3 reports the polygon-circle distance
    with the wrong sign (a 10 cm overlap and a 10 cm gap both read +0.1).

    Returns:
        (n_robots, 3) depths against static shapes (shelves, walls), other robots, and moving
        obstacles (workers, carts).
    """
    world = env.unwrapped.world
    spec = env.unwrapped.config.robot
    poses = world.poses()
    depth = np.zeros((len(world.robots), 3))
    for r in world.robots:
        if not r.in_space:
            continue
        for hit in world.space.shape_query(r.shape):
            if hit.shape is None:
                continue
            col = _KIND_COLUMN.get(hit.shape.collision_type)
            if col is None:
                continue
            if isinstance(hit.shape, pymunk.Circle):
                body = hit.shape.body
                assert body is not None, "a shape in the space has a body"
                cx, cy = body.position
                gap = _box_distance(cx, cy, poses[r.index], spec.length / 2, spec.width / 2)
                d = hit.shape.radius - gap
            else:
                d = max((-p.distance for p in hit.contact_point_set.points), default=0.0)
            depth[r.index, col] = max(depth[r.index, col], d)
    return depth


def _check_geometry(env: Any, report: StressReport) -> np.ndarray:
    world = env.unwrapped.world
    grid = env.unwrapped.layout.grid
    x0, y0, x1, y1 = grid.extent
    poses = world.poses()
    spec = env.unwrapped.config.robot
    hl, hw = spec.length / 2, spec.width / 2
    corners = np.array([[hl, hw], [hl, -hw], [-hl, hw], [-hl, -hw]])
    for x, y, th in poses:
        c, s = math.cos(th), math.sin(th)
        px = x + corners[:, 0] * c - corners[:, 1] * s
        py = y + corners[:, 0] * s + corners[:, 1] * c
        outside = max(x0 - px.min(), px.max() - x1, y0 - py.min(), py.max() - y1, 0.0)
        report.worst_corner_outside = max(report.worst_corner_outside, float(outside))
        inside = x0 <= x < x1 and y0 <= y < y1
        if not inside or outside > CORNER_LIMIT:
            report.out_of_map += 1
        if inside and grid.occupied[grid.world_to_cell(x, y)[::-1]]:
            report.robot_in_shelf += 1
    for o in world.obstacles:
        ox, oy = o.body.position
        if not (x0 <= ox < x1 and y0 <= oy < y1) or grid.occupied[grid.world_to_cell(ox, oy)[::-1]]:
            report.obstacle_in_shelf += 1
    speeds = [abs(r.body.velocity) for r in world.robots if r.in_space]
    if speeds:
        report.max_speed = max(report.max_speed, float(max(speeds)))
    report.robot_steps += len(poses)
    depth = penetration(env)
    report.worst_penetration_pymunk = max(report.worst_penetration_pymunk, float(depth[:, 0].max()))
    report.pymunk_steps_over_limit += int((depth[:, 0] > PENETRATION_LIMIT).sum())
    for j, kind in enumerate(("static", "robot", "obstacle")):
        report.worst_overlap_by_kind[kind] = max(
            report.worst_overlap_by_kind[kind], float(depth[:, j].max())
        )
    return depth


def run_stress(
    n_robots: int = 16,
    steps: int = 20_000,
    *,
    seed: int = 0,
    layout: str = "paper_30x30",
    n_workers: int = 8,
    n_carts: int = 2,
    max_cycles: int = 5_000,
    mode: str = "handling",
    substeps: int | None = None,
) -> StressReport:
    """Runs the stress test and returns its report.

    Args:
        n_robots: robots.
        steps: control steps in total.
        seed: seed of the first reset and of the action stream.
        layout: the layout.
        n_workers: walking workers.
        n_carts: carts.
        max_cycles: episode length; the env is reset once every robot has finished.
        mode: ``"handling"`` (robots get new goals and keep driving) or ``"single"``.
        substeps: physics substeps per control step (None: the config default).

    Returns:
        The :class:`StressReport`.
    """
    report = StressReport(n_robots, n_workers, n_carts)
    physics = {} if substeps is None else {"substeps": substeps}
    env = acodwa_env.parallel_env(
        layout=layout, n_robots=n_robots, max_cycles=max_cycles, physics=physics,
        obstacles={"n_workers": n_workers, "n_carts": n_carts}, tasks={"mode": mode},
    )  # fmt: skip
    rng = np.random.default_rng(seed)
    policy = FullSpeedActions(n_robots, rng)
    index = env.unwrapped.agent_name_mapping
    t0 = time.perf_counter()
    try:
        env.reset(seed=seed)
        report.resets = 1
        while report.steps < steps:
            if not env.agents:
                env.reset()
                report.resets += 1
            acts = policy()
            obs, rew, _, _, infos = env.step({a: acts[index[a]] for a in env.agents})
            report.steps += 1
            depth = _check_geometry(env, report)
            for a, info in infos.items():
                report.worst_clearance_info = min(
                    report.worst_clearance_info, info["min_clearance"]
                )
                deep = info["min_clearance"] < -PENETRATION_LIMIT
                report.clearance_steps_over_limit += int(deep)
                if deep and len(report.incidents) < 20:
                    report.incidents.append({
                        "step": report.steps, "robot": a,
                        "min_clearance": round(info["min_clearance"], 4),
                        "in_contact": {k: info[f"in_contact_{k}"] for k in KINDS},
                        "pymunk_overlap": dict(zip(("static", "robot", "obstacle"),
                                                   depth[index[a]].round(4).tolist(), strict=True)),
                    })  # fmt: skip
                for k in KINDS:
                    report.collisions[k] += info[f"collisions_{k}"]
                report.tasks_completed += int(info["reached_goal"])
            if not (_finite(obs) and _finite(rew) and _finite(infos) and _finite(env.state())):
                report.nonfinite += 1
    except Exception as exc:  # the report must say what broke, not crash the script
        report.errors.append(f"step {report.steps}: {type(exc).__name__}: {exc}")
    report.wall_s = time.perf_counter() - t0
    return report


def plot_reports(paths: list[str], out: str) -> None:
    """Bar chart of the worst overlap by kind for several saved JSON reports (matplotlib Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    reports = [json.loads(Path(p).read_text()) for p in paths]
    kinds = ("static", "robot", "obstacle")
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    width = 0.8 / len(reports)
    for j, r in enumerate(reports):
        sub = r.get("substeps") or DEFAULT_SUBSTEPS
        label = f"{r['n_robots']} robots, {r['steps']:,} steps, {sub} substeps"
        vals = [100 * r["worst_overlap_by_kind"][k] for k in kinds]
        ax.bar(np.arange(3) + (j - (len(reports) - 1) / 2) * width, vals, width, label=label)
    ax.axhline(100 * PENETRATION_LIMIT, color="red", ls="--", lw=1, label="5 cm bound")
    ax.set_xticks(np.arange(3), ["shelf / wall", "robot-robot", "robot-worker/cart"])
    ax.set_ylabel("deepest overlap (cm)")
    ax.set_title("physics stress: random full-speed actions on paper_30x30", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns 0 when every check held."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=16)
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=8, help="moving workers")
    p.add_argument("--carts", type=int, default=2)
    p.add_argument("--max-cycles", type=int, default=5_000)
    p.add_argument("--mode", choices=("handling", "single"), default="handling")
    p.add_argument("--layout", default="paper_30x30")
    p.add_argument(
        "--substeps", type=int, help=f"physics substeps (default: the config's {DEFAULT_SUBSTEPS})"
    )
    p.add_argument("--plot-from", nargs="+", help="saved JSON reports to plot instead of a run")
    p.add_argument("--plot", help="PNG for --plot-from")
    args = p.parse_args(argv)
    if args.plot_from:
        plot_reports(args.plot_from, args.plot or "docs/img/reliability_stress.png")
        return 0
    report = run_stress(
        args.robots, args.steps, seed=args.seed, layout=args.layout, n_workers=args.workers,
        n_carts=args.carts, max_cycles=args.max_cycles, mode=args.mode, substeps=args.substeps,
    )  # fmt: skip
    print(json.dumps(asdict(report) | {"substeps": args.substeps, "ok": report.ok}, indent=2))
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
