"""Fast versions of the long reliability runs: physics stress and sweep kill/resume safety.

The full runs are ``scripts/stress_physics.py`` (16 robots x 20,000 steps, 64 robots x 2,000)
and ``scripts/kill_resume.py`` (five random SIGKILLs, six injected corruptions); their figures
are in docs/reliability.md. These tests run the same code on a budget of a few seconds each.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import load_script
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import acodwa_env
from acodwa_env.config import MAX_SUBSTEP_RATIO, load_config
from acodwa_env.errors import ConfigError, TaskError

ROOT = Path(__file__).resolve().parent.parent


stress = load_script("stress_physics")
kr = load_script("kill_resume")


# ----------------------------------------------------------------------------- physics
def _assert_structurally_sound(report: object) -> None:
    r = report
    assert not r.errors, r.errors
    assert r.robot_in_shelf == 0, "a robot centre entered a shelf cell"
    assert r.obstacle_in_shelf == 0, "a worker/cart centre entered a shelf cell"
    assert r.out_of_map == 0, "a robot left the map"
    assert r.nonfinite == 0, "NaN/inf in observations, rewards, infos or state"


def test_stress_16_robots_default_physics() -> None:
    """16 robots at full speed with workers and carts: nothing tunnels, leaves or goes NaN."""
    r = stress.run_stress(16, 300, seed=1, n_workers=4, n_carts=1)
    _assert_structurally_sound(r)
    assert r.collisions["static"] > 20 and r.collisions["robot"] > 0, "too gentle to test"
    assert r.max_speed > 1.9, "robots never reached full speed"
    # a 1 m shelf is 20 substeps of travel deep: anything near 10 cm would be tunnelling
    assert r.worst_penetration_pymunk < 0.10
    assert r.worst_clearance_info > -0.15


def test_stress_64_robots_default_physics() -> None:
    """64 robots crowd the site: still sound (the clearance bound is the skipped test below)."""
    r = stress.run_stress(64, 60, seed=2, n_workers=8, n_carts=2)
    _assert_structurally_sound(r)
    assert r.collisions["robot"] > 0
    assert r.worst_penetration_pymunk < 0.10


def test_stress_8_substeps_meets_the_5cm_bound() -> None:
    """With 8 substeps every overlap, static or not, stays under 5 cm (min_clearance > -5 cm)."""
    r = stress.run_stress(16, 300, seed=1, n_workers=4, n_carts=1, substeps=8)
    _assert_structurally_sound(r)
    assert r.ok, r.incidents
    assert r.worst_clearance_info > -stress.PENETRATION_LIMIT
    assert r.pymunk_steps_over_limit == 0


def test_regression_default_physics_meets_the_5cm_bound() -> None:
    """64 robots, seed 0: at step 110 robot_12 overlaps a worker by 6.6 cm (min_clearance
    -0.066). Over 20,000 steps with 16 robots: -11.5 cm against a worker, 8.4 cm robot-robot,
    6.4 cm into a shelf (pymunk depth). 8 substeps bring all of them under 4 cm."""
    r = stress.run_stress(64, 120, seed=0, n_workers=8, n_carts=2)
    assert r.worst_clearance_info > -stress.PENETRATION_LIMIT, r.incidents


# ----------------------------------------------------------------------------- limits
# deepest overlap allowed into a shelf or wall, as a fraction of the thinnest half-size. At the
# validated limit (MAX_SUBSTEP_RATIO) scripts/substep_limit.py measured at most 0.41 head-on;
# 300 examples of the sweep below, at most 0.6 (a light robot squeezed by a kinematic worker)
SINK_TOLERANCE = 0.75
EDGE_EXAMPLES = int(os.environ.get("RELIABILITY_EXAMPLES", "10"))


@st.composite
def _near_limit_settings(draw: st.DrawFn) -> dict:
    """Physics and robot settings, with substeps from half to three times the validated need."""
    side = draw(st.sampled_from([0.05, 0.1, 0.2, 0.5, 0.7]))
    robot = {
        "length": side * draw(st.sampled_from([1.0, 1.4])),
        "width": side,
        "v_max": draw(st.sampled_from([0.5, 2.0, 5.0, 10.0])),
        "a_lin": draw(st.sampled_from([0.5, 2.0, 20.0])),
        "mass": draw(st.sampled_from([1.0, 20.0, 100.0, 10_000.0])),
    }
    dt = draw(st.sampled_from([0.02, 0.1, 0.25, 0.5]))
    # the fastest body is a robot or a 1 m/s worker; the thinnest, a robot or a 0.25 m worker
    need = max(robot["v_max"], 1.0) * dt / (MAX_SUBSTEP_RATIO * min(side / 2, 0.25))
    substeps = max(1, math.ceil(need * draw(st.sampled_from([0.5, 0.9, 1.0, 1.2, 3.0]))))
    return {"robot": robot, "physics": {"dt": dt, "substeps": min(substeps, 100)}}


def _run_near_limit(over: dict, seed: int, sim_seconds: float = 20.0) -> float:
    """Random full-speed driving; returns the deepest shelf/wall overlap per thinnest half-size.

    Asserts, at every step, that no robot or worker centre left the site or entered a shelf
    cell and that no footprint corner is more than the thinnest half-size outside the site.
    """
    base = {
        "layout": "small_warehouse_12x12", "n_robots": 4, "max_cycles": 100_000,
        "tasks": {"mode": "handling"}, "obstacles": {"n_workers": 2},
    }  # fmt: skip
    cfg = load_config(base | over)
    env = acodwa_env.parallel_env(cfg)
    try:
        env.reset(seed=seed)
    except TaskError:  # a large robot that does not fit the small map
        return 0.0
    grid = env.unwrapped.layout.grid
    x0, y0, x1, y1 = grid.extent
    rob = cfg.robot
    half = min(rob.length, rob.width, 2 * cfg.obstacles.worker_radius, grid.resolution) / 2
    policy = stress.FullSpeedActions(4, np.random.default_rng(seed), hold=5.0)
    world = env.unwrapped.world
    deepest = 0.0
    n_steps = min(math.ceil(sim_seconds / cfg.physics.dt), 600, 20_000 // cfg.physics.substeps)
    for _ in range(n_steps):
        acts = policy()
        env.step({a: acts[i] for i, a in enumerate(env.agents)})
        for x, y, th in world.poses():
            assert x0 <= x < x1 and y0 <= y < y1, f"robot centre ({x:.2f}, {y:.2f}) off the site"
            assert not grid.occupied[grid.world_to_cell(x, y)[::-1]], "robot centre in a shelf"
            c, s = math.cos(th), math.sin(th)
            ex = abs(c) * rob.length / 2 + abs(s) * rob.width / 2
            ey = abs(s) * rob.length / 2 + abs(c) * rob.width / 2
            out = max(x0 - (x - ex), (x + ex) - x1, y0 - (y - ey), (y + ey) - y1, 0.0)
            assert out <= half, f"a footprint corner is {out:.3f} m outside the site"
        for o in world.obstacles:
            ox, oy = o.body.position
            assert x0 <= ox < x1 and y0 <= oy < y1, "a worker left the site"
        deepest = max(deepest, float(stress.penetration(env)[:, 0].max()))
    return deepest / half


@settings(max_examples=EDGE_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(over=_near_limit_settings(), seed=st.integers(0, 2**16))
def test_settings_that_pass_validation_do_not_tunnel(over: dict, seed: int) -> None:
    """Physics and robot settings around the substep limit: refused with the fix named, or no
    body leaves the site and none sinks into a shelf deeper than SINK_TOLERANCE half-sizes."""
    try:
        depth = _run_near_limit(over, seed)
    except ConfigError as exc:
        event("refused")
        assert "raise physics.substeps to >= " in str(exc) or "lower physics.dt" in str(exc)
        return
    event("accepted")
    event(f"deepest shelf overlap <= {math.ceil(depth * 10) / 10:.1f} half-sizes")
    assert depth <= SINK_TOLERANCE, f"sank {depth:.2f} half-sizes into a shelf with {over}"


def test_regression_tunnelling_settings_are_refused() -> None:
    """dt 0.5 s at 1 substep put a robot 53 m off the site; a 5 cm robot at 10 m/s, 110 m."""
    cases = [
        ({"physics": {"dt": 0.5, "substeps": 1}}, 16),
        ({"robot": {"length": 0.05, "width": 0.05, "v_max": 10, "a_lin": 20}}, None),
        ({"physics": {"substeps": 1}}, 4),
        ({"physics": {"dt": 1.0}}, 32),
    ]
    for over, need in cases:
        with pytest.raises(ConfigError) as info:
            load_config(over)
        msg = str(info.value)
        if need is None:
            assert "lower physics.dt (at most 0.0625 s at 100 substeps)" in msg, msg
        else:
            assert f"raise physics.substeps to >= {need}" in msg, msg
            deeper = load_config(over, {"physics.substeps": need})  # the fix named is enough
            assert deeper.physics.substeps == need


def test_regression_feather_robot_is_refused() -> None:
    """robot.mass=1e-300 was accepted and the robot never moved (its inertia underflows)."""
    with pytest.raises(ConfigError, match=r"robot\.mass.*greater than or equal to 1"):
        load_config(None, ["robot.mass=1e-300"])


# ----------------------------------------------------------------------------- sweeps
def _has_cli() -> bool:
    return (ROOT / "baselines" / "evaluate.py").exists() and (
        ROOT / "configs" / "planners"
    ).is_dir()


needs_cli = pytest.mark.skipif(not _has_cli(), reason="the evaluation CLI is not in this checkout")


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A tiny experiment (2 policies x 3 seeds x 2 robots) and its uninterrupted run folder."""
    work = tmp_path_factory.mktemp("sweep")
    kr.snapshot_code(work)  # one frozen copy of the code for every run of this module
    exp = kr.write_experiment(work, seeds=3, max_cycles=60)
    done = kr.run_cli(exp, work / "reference", "--workers", "1")
    assert done.returncode == 0, done.stderr
    return exp, work / "reference"


@needs_cli
def test_sigkill_mid_sweep_then_resume_equals_uninterrupted(
    reference: tuple[Path, Path], tmp_path: Path
) -> None:
    """SIGKILL the CLI (and its worker processes) once episodes are stored; --resume finishes
    with exactly the uninterrupted run's rows."""
    exp, ref = reference
    folder = tmp_path / "killed"
    proc = subprocess.Popen(
        kr.cli_args(exp, folder, "--workers", "2"), cwd=kr.CLI_ROOT, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while kr.stored_episodes(folder) < 1 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    killed_mid_run = proc.poll() is None
    if killed_mid_run:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert killed_mid_run, "the sweep finished before it could be killed"
    stored = kr.stored_episodes(folder)
    assert 1 <= stored < 6
    extra = ("--resume", "--repair") if kr.verify(folder) else ("--resume",)
    done = kr.run_cli(exp, folder, "--workers", "2", *extra)
    assert done.returncode == 0, done.stderr
    assert f"{6 - stored} episodes run" in done.stdout or "--repair" in extra
    assert kr.compare(ref, folder) == []


def _resume_in_process(exp: Path, folder: Path, capsys: pytest.CaptureFixture[str]) -> tuple:
    """``baselines.evaluate.main([... --resume])`` in this process: (exit status, stderr)."""
    from baselines.evaluate import main

    capsys.readouterr()
    status = main([str(exp), "--output", str(folder), "--resume", "--no-progress"])
    return status, capsys.readouterr().err


@needs_cli
@pytest.mark.parametrize(
    "fault", ["csv_cut_mid_line", "csv_garbled_digit", "index_record_lost", "csv_rows_swapped"]
)
def test_corrupted_results_are_reported_not_merged(
    reference: tuple[Path, Path], tmp_path: Path, fault: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A damaged results file makes --resume exit 2 naming the damage, files left as they were."""
    exp, ref = reference
    folder = tmp_path / fault
    shutil.copytree(ref, folder)
    kr.FAULTS[fault](folder)
    assert kr.verify(folder) is not None
    before = {n: (folder / n).read_bytes() for n in ("results.csv", "results.index.jsonl")}
    status, err = _resume_in_process(exp, folder, capsys)
    assert status == 2 and "damaged" in err, err
    after = {n: (folder / n).read_bytes() for n in ("results.csv", "results.index.jsonl")}
    assert after == before, "a refused resume modified the results"


@needs_cli
def test_repair_reruns_the_cut_episodes(reference: tuple[Path, Path], tmp_path: Path) -> None:
    """After a cut mid-line, --resume --repair reruns the cut episode and matches the reference."""
    exp, ref = reference
    folder = tmp_path / "cut"
    shutil.copytree(ref, folder)
    kr.FAULTS["csv_cut_mid_line"](folder)
    repaired = kr.run_cli(exp, folder, "--resume", "--repair")
    assert repaired.returncode == 0, repaired.stderr
    assert "1 episodes run" in repaired.stdout
    assert kr.compare(ref, folder) == []
    assert kr.verify(folder) is None


@needs_cli
def test_compare_detects_a_changed_metric(reference: tuple[Path, Path], tmp_path: Path) -> None:
    """The comparison the sweep tests rely on does see a one-digit change in a metric."""
    _, ref = reference
    folder = tmp_path / "edited"
    shutil.copytree(ref, folder)
    kr.FAULTS["csv_garbled_digit"](folder)
    assert kr.compare(ref, folder) != []


@needs_cli
def test_regression_truncated_metadata_can_be_resumed(
    reference: tuple[Path, Path], tmp_path: Path
) -> None:
    """metadata.json is rewritten with a plain write_text at start and end of every run, so a
    kill during that write leaves half a file; --resume (even --repair) then refuses with
    "not valid JSON ... pass --overwrite", which discards every verified episode. Expected:
    atomic writes (temp file + os.replace), or --repair rebuilding it."""
    exp, ref = reference
    folder = tmp_path / "meta"
    shutil.copytree(ref, folder)
    kr.FAULTS["metadata_truncated"](folder)
    done = kr.run_cli(exp, folder, "--resume", "--repair")
    assert done.returncode == 0, done.stderr
    assert kr.compare(ref, folder) == []


def test_regression_carts_turn_smoothly() -> None:
    """A cart's heading jumps by up to 2.36 rad (135 degrees) in one 0.1 s step at a waypoint:
    obstacles.py sets ``body.angle = atan2(uy, ux)``. Its corners teleport into whatever is
    beside it (64 robots, 8 substeps: a 7.3 cm robot-cart overlap at step 1960). Expected: the
    heading turns at a bounded rate (here: at most 5 rad/s)."""
    import acodwa_env

    env = acodwa_env.parallel_env(n_robots=1, obstacles={"n_carts": 2}, max_cycles=10_000)
    env.reset(seed=0)
    world = env.unwrapped.world
    prev = [o.body.angle for o in world.obstacles]
    worst = 0.0
    for _ in range(300):
        env.step({a: [0.0, 0.0] for a in env.agents})
        cur = [o.body.angle for o in world.obstacles]
        turns = [
            abs((c - p + math.pi) % (2 * math.pi) - math.pi) for c, p in zip(cur, prev, strict=True)
        ]
        worst = max(worst, *turns)
        prev = cur
    assert worst <= 0.5, f"a cart turned {worst:.2f} rad in one control step"


def test_regression_min_clearance_reports_shelf_overlap() -> None:
    """Shelf overlap reads negative, and a start whose footprint overlaps a shelf is refused.

    Was: ``min_clearance`` sampled an unsigned field (0 inside shelves), so a robot 30 cm inside
    a shelf reported 0.0, and the start was accepted because only its centre cell was checked.
    """
    import acodwa_env
    from acodwa_env.errors import TaskError
    from acodwa_env.sim.world import World

    # cell (1, 4) of small_warehouse_12x12 is free and (2, 4) a shelf: its face is at x = 2.0
    kw = {"layout": "small_warehouse_12x12", "n_robots": 1}
    tasks = {"starts": [(1.95, 4.5, 0.0)], "goals": [(1.5, 10.5)]}
    with pytest.raises(TaskError, match="overlaps"):
        acodwa_env.parallel_env(**kw, tasks=tasks).reset(seed=0)
    env = acodwa_env.parallel_env(**kw)
    world = World(
        env.layout, env.config, np.array([[1.95, 4.5, 0.0]]), [], np.random.default_rng(0)
    )
    poses, _ = world.state()
    clearance = world.clearance(poses, world.bodies(poses), np.ones(1, bool))
    assert clearance[0] == pytest.approx(-0.30, abs=0.03)


def test_random_starts_that_overlap_are_drawn_again() -> None:
    """16 robots on 0.5 m generated floor plans: random starts in neighbouring cells overlap.

    Was: the episode was refused with a TaskError (tuning layout 1, seeds 0, 6-9). Now the starts
    are drawn again; every robot starts clear, and given starts that overlap are still refused.
    """
    import acodwa_env
    from acodwa_env.errors import TaskError

    env = acodwa_env.parallel_env(
        layout="generated:1", n_robots=16, max_cycles=5, obstacles={"n_workers": 4}
    )
    for seed in (0, 6, 7, 8, 9):
        env.reset(seed=seed)
        world = env.unwrapped.world
        poses, _ = world.state()
        clearance = world.clearance(poses, world.bodies(poses), np.ones(16, bool))
        assert clearance.min() >= -0.01
    env.reset(seed=6)
    first = env.unwrapped.episode_context("robot_0").start
    env.reset(seed=7)
    env.reset(seed=6)
    assert env.unwrapped.episode_context("robot_0").start == first  # the same draws
    tasks = {"starts": [(1.95, 4.5, 0.0)], "goals": [(1.5, 10.5)]}
    with pytest.raises(TaskError, match="overlaps"):
        acodwa_env.parallel_env(layout="small_warehouse_12x12", n_robots=1, tasks=tasks).reset(
            seed=0
        )


def test_random_starts_that_touch_are_drawn_again() -> None:
    """A random start within the physics' 1 cm slop of another robot counted contact events
    before any action (tuning layout 15, 16 robots, 3 workers, seed 2: 3.9 mm deep, 2 robot
    events at step 0). Random starts are now drawn until no footprint touches anything."""
    import acodwa_env

    env = acodwa_env.parallel_env(
        layout="generated:15", n_robots=16, max_cycles=5, obstacles={"n_workers": 3},
        tasks={"min_distance": 10.0},
    )  # fmt: skip
    env.reset(seed=2)
    world = env.unwrapped.world
    poses, _ = world.state()
    assert world.clearance(poses, world.bodies(poses), np.ones(16, bool)).min() >= 0.0
    _, _, _, _, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert sum(i["collisions_robot"] + i["collisions_static"] for i in infos.values()) == 0
