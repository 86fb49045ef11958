"""The DWA's candidate kernel against its reference: bit-identical scores, choices, episodes.

``scoring="kernel"`` evaluates the candidates (rollouts, clearance with skipped probes, first
contacts, critics, eq 15, the choice of eq 18) in numba kernels; ``scoring="reference"`` is the
numpy critics and objective on the rollout kernel. Both must agree exactly, so that the kernel
changes no trajectory.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import acodwa_env
from acodwa_env.config import LidarConfig, RobotConfig
from acodwa_env.errors import ConfigError
from acodwa_env.grid import OccupancyGrid
from acodwa_env.layouts import Layout, load_layout
from acodwa_env.policy import EpisodeContext
from baselines.local_controllers import kernels
from baselines.local_controllers.aco_weights import GapPheromoneWeights
from baselines.local_controllers.critics import Footprint, field_at
from baselines.local_controllers.dwa import DynamicWindowController
from baselines.local_controllers.scan import process_scan, static_distance_field, synthetic_scan
from baselines.registry import make_policy

ANGLES = np.linspace(-math.pi, math.pi, 64, endpoint=False)
ROLLOUT_FIELDS = (
    "v", "w", "t", "x", "y", "theta", "clearance", "min_clearance", "t_hit", "d_free",
    "t_hit_dynamic", "min_dynamic_clearance",
)  # fmt: skip


def _pair(**params) -> tuple[DynamicWindowController, DynamicWindowController]:
    return (
        DynamicWindowController(scoring="kernel", **params),
        DynamicWindowController(scoring="reference", **params),
    )


def assert_same_candidates(fast, ref, args, weights=None) -> bool:
    """Kernel and reference give equal rollouts, scores, U_a and choice; True if U_a ≠ ∅."""
    r1, s1, ok1 = fast._candidates(*args)
    r2, s2, ok2 = ref._candidates(*args)
    for name in ROLLOUT_FIELDS:
        a, b = getattr(r1, name), getattr(r2, name)
        assert np.array_equal(a, b), f"rollouts.{name} differ"
    assert r1.start == r2.start and r1.start_clearance == r2.start_clearance
    assert list(s1) == list(s2)
    for k in s1:
        assert np.array_equal(s1[k], s2[k]), f"score {k} differs"
    assert np.array_equal(ok1, ok2)
    if not ok1.any():
        return False
    w = dict(fast.weights) if weights is None else weights
    b1, n1 = fast._choose(s1, ok1, w)
    b2, n2 = ref._choose(s2, ok2, w)
    assert b1 == b2
    for k in n1:
        assert np.array_equal(n1[k], n2[k]), f"normalised {k} differs"
    return True


def _random_context(rng: np.random.Generator) -> EpisodeContext:
    occ = np.zeros((12, 20), dtype=bool)
    for _ in range(int(rng.integers(2, 6))):
        x, y = int(rng.integers(0, 18)), int(rng.integers(0, 10))
        occ[y : y + int(rng.integers(1, 3)), x : x + int(rng.integers(1, 5))] = True
    occ[6, 4] = False
    layout = Layout("random", OccupancyGrid(occ), np.zeros((0, 2), dtype=np.int64))
    return EpisodeContext(
        "robot_0", layout, (4.5, 6.5, 0.0), (18.5, 6.5), RobotConfig(), LidarConfig(n_rays=64),
        ANGLES, 0.1, 0.3,
    )  # fmt: skip


def test_kernel_equals_the_reference_on_random_scenes():
    rng = np.random.default_rng(7)
    admissible = 0
    for scene in range(60):
        ctx = _random_context(rng)
        params = {
            "inflation_rate": float(rng.choice([0.0, 0.05])),
            "dynamic_inflation": float(rng.choice([0.05, 0.1])),
            "reaction": bool(rng.random() < 0.8),
            "angular_admissibility": bool(rng.random() < 0.8),
            "heading_margin": float(rng.uniform(0.2, 0.8)),
        }
        if scene % 3 == 0:
            params["weights"] = {"velocity": 0.2, "heading": 0.5, "clearance": 0.3}
        fast, ref = _pair(**params)
        fast.reset(ctx)
        ref.reset(ctx)
        free = np.argwhere(~ctx.layout.grid.occupied)
        for _ in range(5):
            iy, ix = free[rng.integers(len(free))]
            # near shelves too: the offset may put the footprint into contact
            pose = (ix + rng.uniform(0, 1), iy + rng.uniform(0, 1), rng.uniform(-math.pi, math.pi))
            circles = [
                (pose[0] + rng.uniform(-2.5, 2.5), pose[1] + rng.uniform(-2.5, 2.5), 0.3)
                for _ in range(int(rng.integers(0, 4)))
            ]
            ranges = synthetic_scan(ctx.layout.grid, pose, ANGLES, 5.0, circles or None)
            scan = process_scan(ranges, ANGLES, pose, 5.0, static_distance_field(ctx.layout.grid))
            n_dyn = len(scan.dynamic_points)
            if n_dyn and rng.random() < 0.7:
                scan = replace(scan, dynamic_velocities=rng.normal(0.0, 0.6, (n_dyn, 2)))
            vel = (rng.uniform(0.0, 1.5), rng.uniform(-1.0, 1.0))
            v, w = fast.sample(*vel)
            target = (pose[0] + rng.uniform(-4, 4), pose[1] + rng.uniform(-4, 4))
            cap = None if rng.random() < 0.3 else float(rng.uniform(0.1, 1.5))
            args = (pose, v, w, scan, target, None, None, cap)
            admissible += assert_same_candidates(fast, ref, args)
            d1 = fast.compute(pose, vel, target, scan, speed_cap=cap)
            d2 = ref.compute(pose, vel, target, scan, speed_cap=cap)
            assert (d1.v, d1.w, d1.mode, d1.predicted_clearance) == (
                d2.v, d2.w, d2.mode, d2.predicted_clearance
            )  # fmt: skip
            assert d1.breakdown == d2.breakdown and d1.weights == d2.weights
    assert admissible > 200  # the choice itself was compared on most scenes


def test_turn_room_kernel_equals_the_reference_near_shelves():
    """The braking-stop room check of the clearance floor: kernel and numpy reference agree on
    every needed candidate, both outcomes occur, and unneeded candidates are never kept."""
    rng = np.random.default_rng(5)
    kept = dropped = 0
    for _ in range(40):
        ctx = _random_context(rng)
        fast, ref = _pair(clearance_floor=0.02)
        fast.reset(ctx)
        ref.reset(ctx)
        free = np.argwhere(~ctx.layout.grid.occupied)
        iy, ix = free[rng.integers(len(free))]
        pose = (ix + rng.uniform(0, 1), iy + rng.uniform(0, 1), rng.uniform(-math.pi, math.pi))
        v, w = fast.sample(rng.uniform(0.0, 1.5), rng.uniform(-1.0, 1.0))
        r = ref._static(pose, v, w)
        k = ref._stop_sample(r)
        need = rng.random(len(v)) < 0.8
        a = fast._keeps_turn_room(pose, r, k, need)
        b = ref._keeps_turn_room(pose, r, k)
        assert np.array_equal(a[need], b[need])
        assert not a[~need].any()
        kept += int(b[need].sum())
        dropped += int((~b[need]).sum())
    assert kept > 100 and dropped > 100  # both branches, and the straight drive, were compared


def _smooth_field(rng, h, w):
    yy, xx = np.mgrid[0:h, 0:w] * 0.05
    f = 0.5 + 0.4 * np.sin(xx * rng.uniform(0.5, 3)) * np.cos(yy * rng.uniform(0.5, 3))
    return kernels.as_float_field(f - rng.uniform(0.0, 0.6))


def test_skipped_probes_never_change_a_clearance_even_at_the_field_border():
    """The candidate kernel's clearances equal rollout_clearance's (every probe read) on smooth
    and rough fields, with poses inside, at and beyond the field's border (it reads 0 outside,
    where the slope bound does not hold)."""
    rng = np.random.default_rng(3)
    fp = Footprint(0.7, 0.5, 0.05, 3)
    offsets, probes = np.ascontiguousarray(fp.offsets), np.ascontiguousarray(fp.corners)
    t = np.arange(1, 21) * 0.1
    skipped = ended = 0
    for trial in range(40):
        vals = _smooth_field(rng, 60, 80)
        if trial % 4 == 0:
            vals = kernels.as_float_field(rng.normal(0.3, 0.3, (60, 80)))  # steep: G large
        slope, reach = kernels.edge_bound(probes, vals, 0.05)
        x0, y0 = rng.uniform(-0.5, 4.5), rng.uniform(-0.5, 3.5)  # the field is 4 x 3 m
        v, w = rng.uniform(0, 1.5, 30), rng.uniform(-1.5, 1.5, 30)
        w[:3] = 0.0
        pts = rng.uniform(-1, 5, (int(rng.integers(0, 8)), 2))
        pvel = rng.normal(0, 0.5, pts.shape)
        common = (
            x0, y0, rng.uniform(-3, 3), v, w, t, offsets, fp.radius, probes, fp.half_length,
            fp.half_width, vals, 0.0, 0.0, 0.05, pts, pvel, 0.1, 0.05,
        )  # fmt: skip
        ref = kernels.rollout_clearance(*common, fp.inflation)
        out = kernels.candidate_kernel(
            *common, slope, reach, fp.inflation, 1.0, 1.0, 0.5, 1.5, math.nan, 0.1, 2.5, 3.0, True
        )
        for a, b in zip(out[:5], (*ref[:4], ref[5]), strict=True):
            assert np.array_equal(a, b)
        assert np.array_equal(out[9], ref[4].min(axis=1))  # the dynamic clearance
        # the rollouts end at their first hit: inf after it, the dynamic clearance goes on
        hit = ref[3] <= kernels._hit_threshold(ref[5], fp.inflation)
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), t.size)
        after = np.arange(t.size)[None, :] > first[:, None]
        assert np.isinf(ref[3][after]).all() and np.isfinite(ref[3][~after]).all()
        if len(pts):
            assert np.isfinite(ref[4][after]).all()
        skipped += int(slope < 2.0)
        ended += int(after.any())
    assert skipped > 20 and ended > 20


def test_edge_bound_is_the_field_slope_and_the_probes_reach():
    fp = Footprint(0.7, 0.5, 0.05, 3)
    vals = _smooth_field(np.random.default_rng(2), 40, 50)
    slope, reach = kernels.edge_bound(fp.corners, vals, 0.05)
    assert slope == kernels.field_slope(vals, 0.05)
    assert reach == pytest.approx(math.hypot(0.4, 0.3) + 0.05)


def test_field_slope_bounds_the_bilinear_read():
    grid = OccupancyGrid(np.random.default_rng(0).random((10, 14)) < 0.25)
    field = static_distance_field(grid, 0.05, signed=True)
    vals = kernels.as_float_field(field.values)
    slope = kernels.field_slope(vals, field.resolution)
    assert 0.99 < slope < 1.01  # a distance field
    rng = np.random.default_rng(1)
    ox, oy = float(field.origin[0]), float(field.origin[1])
    for _ in range(3000):
        p = rng.uniform([ox, oy], [ox + 16.0, oy + 12.0])  # the field: 16 x 12 m
        q = np.clip(p + rng.normal(0, 0.3, 2), [ox, oy], [ox + 15.999, oy + 11.999])
        fp_, fq = (kernels._field(vals, ox, oy, 0.05, *z) for z in (p, q))
        assert abs(fp_ - fq) <= slope * float(np.abs(p - q).sum()) + 1e-9


def test_candidate_grid_equals_numpy_linspace():
    rng = np.random.default_rng(5)
    for _ in range(300):
        n_v, n_w = int(rng.integers(1, 12)), int(rng.integers(1, 25))
        fast, ref = _pair(n_v=n_v, n_w=n_w)
        vel = (float(rng.uniform(-0.5, 2.5)), float(rng.choice([0.0, rng.uniform(-2, 2)])))
        for a, b in zip(fast.sample(*vel), ref.sample(*vel), strict=True):
            assert np.array_equal(a, b) and a.dtype == b.dtype and a.shape == b.shape


def test_scoring_is_checked():
    with pytest.raises(ConfigError, match="scoring"):
        DynamicWindowController(scoring="fast")


def _policy(scoring: str):
    backend = "kernel" if scoring == "kernel" else "reference"
    return make_policy(
        "aco_dwa",
        **{"local_controller.params.scoring": scoring, "weights.params.backend": backend},
    )


def _episode(scoring: str, steps: int, record: list | None = None):
    env = acodwa_env.parallel_env("paper_multi", n_robots=4, max_cycles=steps)
    obs, _ = env.reset(seed=1000)
    pols = {}
    for i, a in enumerate(env.agents):
        pols[a] = _policy(scoring)
        pols[a].reset(env.unwrapped.episode_context(a), seed=i)
    if record is not None:  # log what robot_0's controller evaluates
        ctl = pols["robot_0"].local
        inner = ctl._candidates

        def logged(*args):
            record.append((args, ctl))
            return inner(*args)

        ctl._candidates = logged
    poses, actions_log = [], []
    while env.agents:
        actions = {a: pols[a].act(obs[a]) for a in env.agents}
        actions_log.append(np.array([actions[a] for a in sorted(actions)]))
        obs, _, _, _, infos = env.step(actions)
        poses.append(np.array([infos[a]["pose"] for a in sorted(infos)]))
    return np.array(poses), np.array(actions_log), pols


def test_a_paper_site_episode_is_identical_with_the_kernel_and_the_reference():
    record: list = []
    poses_k, act_k, pols = _episode("kernel", 200, record)
    poses_r, act_r, _ = _episode("reference", 200)
    assert np.array_equal(act_k, act_r)
    assert np.array_equal(poses_k, poses_r)
    assert np.abs(poses_k[-1] - poses_k[0]).max() > 1.0  # the robots went somewhere
    # the logged decisions of robot_0, replayed: every candidate score equal
    assert len(record) >= 190
    ctx = pols["robot_0"].context
    fast, ref = (_policy(s).local for s in ("kernel", "reference"))
    fast.reset(ctx)
    ref.reset(ctx)
    chosen = sum(assert_same_candidates(fast, ref, args) for args, _ in record[:200])
    assert chosen > 100


def test_the_adapter_path_is_identical_too():
    """ACO-DWA with dynamic_ttc, dynamic_brake and the clearance floor on (aco_dwa.yaml)."""
    rng = np.random.default_rng(11)
    layout = load_layout("paper_30x30")  # aisles and shelf blocks: dense areas, gaps
    ctx = EpisodeContext(
        "robot_0", layout, (8.0, 9.0, 0.3), (29.5, 29.5), RobotConfig(), LidarConfig(n_rays=64),
        ANGLES, 0.1, 0.3,
    )  # fmt: skip
    params = {"dynamic_ttc": 1.5, "dynamic_brake": True, "clearance_floor": 0.02}
    fast = DynamicWindowController(scoring="kernel", weight_adapter=GapPheromoneWeights(), **params)
    slow = GapPheromoneWeights(backend="reference")
    ref = DynamicWindowController(scoring="reference", weight_adapter=slow, **params)
    fast.reset(ctx)
    ref.reset(ctx)
    pose, vel = (8.0, 9.0, 0.3), (0.6, 0.0)
    dense = 0
    for _ in range(80):
        circles = [(pose[0] + rng.uniform(1.2, 2.0), pose[1] + rng.uniform(-1.0, 1.0), 0.3)
                   for _ in range(2)]  # fmt: skip
        ranges = synthetic_scan(ctx.layout.grid, pose, ANGLES, 5.0, circles)
        scan = process_scan(ranges, ANGLES, pose, 5.0, static_distance_field(ctx.layout.grid))
        d1 = fast.compute(pose, vel, (12.0, 9.5), scan)
        d2 = ref.compute(pose, vel, (12.0, 9.5), scan)
        assert (d1.v, d1.w, d1.mode, d1.weights) == (d2.v, d2.w, d2.mode, d2.weights)
        assert fast.weight_adapter.pheromone == slow.pheromone
        dense += bool(slow.gaps)
        th = pose[2] + d1.w * 0.1
        pose = (pose[0] + d1.v * 0.1 * math.cos(th), pose[1] + d1.v * 0.1 * math.sin(th), th)
        vel = (d1.v, d1.w)
    assert dense > 10  # gaps were found and pheromone deposited


def _poses_near_shelves(d, rng, n, tight):
    """``n`` poses beside shelves (centre 0.2-0.6 m from the floor plan), ``tight`` of them with
    the body under 5 cm from it (some touching), the rest 5-30 cm; with their body clearance."""
    f = d.field
    hi = np.asarray(f.origin) + np.array(f.values.shape[::-1]) * f.resolution
    out: list[tuple[float, float, float]] = []
    n_tight = 0
    while len(out) < n:
        x, y = rng.uniform(f.origin[0], hi[0]), rng.uniform(f.origin[1], hi[1])
        if not 0.2 < float(field_at(f, np.array(x), np.array(y))) < 0.6:
            continue
        th = rng.uniform(-math.pi, math.pi)
        b = d._body_clearance((x, y, th))
        is_tight = -0.02 <= b < 0.05
        if (is_tight and n_tight < tight) or (0.05 <= b < 0.3 and len(out) - n_tight < n - tight):
            out.append((x, y, th))
            n_tight += is_tight
    return out


@pytest.mark.parametrize(
    ("spec", "resolution"),
    [("paper_30x30", 1.0), ("generated:0", 1.0), ("generated:4", 0.5), ("generated:11", 1.0)],
)
def test_clear_heading_equals_its_reference_near_shelves(spec, resolution):
    """The stall escape's heading search (one kernel call per alignment sweep, stopping at the
    first blocked heading) returns exactly the heading of the reference (one evaluator call per
    sweep heading, then min), on the paper site and tuning layouts, bearings all round, a third
    of the poses with the body under 5 cm from a shelf."""
    rng = np.random.default_rng(sum(map(ord, spec)))  # a fixed seed per layout
    ctx = EpisodeContext(
        "robot_0", load_layout(spec, resolution=resolution), (1.0, 1.0, 0.0), (2.0, 2.0),
        RobotConfig(), LidarConfig(n_rays=64), ANGLES, 0.1, 0.3,
    )  # fmt: skip
    d = make_policy("aco_dwa").local  # the stack's controller and field
    d.reset(ctx)
    found = 0
    for i, pose in enumerate(_poses_near_shelves(d, rng, 48, 16)):
        # the bearing: anywhere, or close to the heading (the small turns first)
        off = rng.uniform(-math.pi, math.pi) if i % 2 else rng.uniform(-0.3, 0.3)
        new = d.clear_heading(pose, pose[2] + off)
        ref = d._clear_heading_reference(pose, pose[2] + off)
        assert new == ref, f"{spec} {pose} bearing {pose[2] + off}: {new} != {ref}"
        found += new is not None
    assert found > 0  # headings were found (and compared), not only None


def test_sweep_blocked_is_min_of_the_start_clearances_on_both_backends():
    """RolloutEvaluator.sweep_blocked against min(start clearance per heading) <= need, with
    ``need`` at a clearance of the sweep itself (the ``<=`` boundary), just below the minimum
    and above it, for the numba kernel and the numpy backend."""
    rng = np.random.default_rng(3)
    ctx = EpisodeContext(
        "robot_0", load_layout("generated:4", resolution=0.5), (1.0, 1.0, 0.0), (2.0, 2.0),
        RobotConfig(), LidarConfig(n_rays=64), ANGLES, 0.1, 0.3,
    )  # fmt: skip
    blocked = free = 0
    for backend in ("numba", "numpy"):
        d = DynamicWindowController(backend=backend)
        d.reset(ctx)
        body = d._body_evaluator()
        for x, y, th in _poses_near_shelves(d, rng, 12, 4):
            sweep = th + np.linspace(0.0, rng.uniform(-2.0, 2.0), int(rng.integers(2, 40)))[1:]
            clear = [d._body_clearance((x, y, h)) for h in sweep]
            lowest = min(clear)
            for need in (
                clear[int(rng.integers(len(clear)))],
                lowest,
                np.nextafter(lowest, -1),
                0.03,
            ):
                want = min(clear) <= need
                assert body.sweep_blocked(x, y, sweep, float(need)) == want
                blocked += want
                free += not want
    assert blocked > 20 and free > 20
    with pytest.raises(ValueError):
        body.sweep_blocked(1.0, 1.0, np.zeros(0), 0.0)
