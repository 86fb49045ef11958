from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from acodwa_env.config import LidarConfig, RobotConfig
from acodwa_env.errors import ConfigError
from acodwa_env.grid import OccupancyGrid
from acodwa_env.kinematics import unicycle_step
from acodwa_env.layouts import Layout
from acodwa_env.policy import EpisodeContext
from baselines.local_controllers import kernels
from baselines.local_controllers.critics import (
    CRITICS,
    CriticContext,
    Footprint,
    field_at,
    footprint_clearance,
    make_critic,
    rectangle_point_distance,
)
from baselines.local_controllers.dwa import DynamicWindowController, normalise
from baselines.local_controllers.scan import (
    cluster_obstacles,
    process_scan,
    static_distance_field,
    synthetic_scan,
)

ANGLES = np.linspace(-math.pi, math.pi, 64, endpoint=False)


def make_context(occupied: np.ndarray, start=(1.5, 1.5, 0.0), goal=(8.5, 1.5)) -> EpisodeContext:
    grid = OccupancyGrid(occupied)
    layout = Layout("test", grid, np.zeros((0, 2), dtype=np.int64))
    return EpisodeContext(
        "robot_0", layout, start, goal, RobotConfig(), LidarConfig(n_rays=64), ANGLES, 0.1, 0.3
    )


def open_context(w: int = 20, h: int = 10) -> EpisodeContext:
    return make_context(np.zeros((h, w), dtype=bool), start=(5.0, 5.0, 0.0), goal=(15.0, 5.0))


def scan_for(ctx, pose, circles=None, rng=5.0):
    ranges = synthetic_scan(ctx.layout.grid, pose, ANGLES, rng, circles)
    return process_scan(ranges, ANGLES, pose, rng, static_distance_field(ctx.layout.grid))


def test_synthetic_scan_matches_geometry():
    ctx = open_context()
    ranges = synthetic_scan(ctx.layout.grid, (5.0, 5.0, 0.0), np.array([0.0, math.pi / 2]), 20.0)
    assert ranges[0] == pytest.approx(15.0, abs=0.02)  # map edge at x = 20
    assert ranges[1] == pytest.approx(5.0, abs=0.02)
    r = synthetic_scan(ctx.layout.grid, (5.0, 5.0, 0.0), np.array([0.0]), 5.0, [(7.0, 5.0, 0.5)])
    assert r[0] == pytest.approx(1.5, abs=1e-6)


def test_scan_points_static_dynamic_split_and_clusters():
    ctx = open_context()
    pose = (5.0, 5.0, 0.0)
    scan = scan_for(ctx, pose, circles=[(7.0, 5.0, 0.3)])
    # the circle's hits are dynamic; everything within range of the map edge is static
    assert scan.dynamic_points.shape[0] >= 3
    assert np.all(np.hypot(*(scan.dynamic_points - [7.0, 5.0]).T) == pytest.approx(0.3, abs=0.02))
    assert not scan.hit.all()  # rays towards the far edges return max range and are dropped
    obs = cluster_obstacles(scan, ctx.layout.grid, sensing_range=3.0)
    dyn = [o for o in obs if not o.static]
    assert len(dyn) == 1
    assert dyn[0].distance == pytest.approx(1.7, abs=0.02)
    assert dyn[0].bearing == pytest.approx(0.0, abs=0.06)
    assert dyn[0].identity[0] == "dyn"


def test_cluster_splits_on_range_jump_and_uses_block_ids():
    occ = np.zeros((12, 12), dtype=bool)
    occ[7:9, 3:5] = True  # block A ahead-left
    occ[2:4, 3:5] = True  # block B ahead-right
    ctx = make_context(occ, start=(1.0, 6.0, 0.0))
    scan = scan_for(ctx, (1.0, 6.0, 0.0), rng=3.5)
    obs = cluster_obstacles(scan, ctx.layout.grid, sensing_range=3.5)
    ids = {o.identity for o in obs if o.identity[0] == "shelf"}
    assert len(ids) == 2
    assert len(obs) == len({o.identity for o in obs})  # merged per block


def test_rectangle_distance_exact():
    d = rectangle_point_distance(
        np.array([0.0]),
        np.array([0.0]),
        np.array([0.0]),
        np.array([[1.0, 0.0], [0.0, 0.1]]),
        0.35,
        0.25,
    )
    assert d[0] == pytest.approx(-0.15)  # (0, 0.1) lies inside, 0.15 from the long side
    d2 = rectangle_point_distance(
        np.array([0.0]),
        np.array([0.0]),
        np.array([math.pi / 2]),
        np.array([[0.0, 1.0]]),
        0.35,
        0.25,
    )
    assert d2[0] == pytest.approx(0.65)


def test_footprint_clearance_in_open_field_and_parked_in_a_cell():
    ctx = open_context()
    field = static_distance_field(ctx.layout.grid)
    fp = Footprint()
    c = footprint_clearance(
        np.array([5.0]), np.array([5.0]), np.array([0.0]), fp, field, np.zeros((0, 2))
    )
    assert c[0] == pytest.approx(5.0 - 0.40, abs=0.06)  # inflated rear edge at x = 4.6
    # a 0.7 m robot parked in the corner cell of the map is not "in contact"
    c2 = footprint_clearance(
        np.array([0.5]), np.array([0.5]), np.array([0.0]), fp, field, np.zeros((0, 2))
    )
    assert 0.0 < c2[0] < 0.2


def test_dynamic_window_bounds():
    ctx = open_context()
    dwa = DynamicWindowController()
    dwa.reset(ctx)
    v_lo, v_hi, w_lo, w_hi = dwa.window(1.0, 0.0)
    assert (v_lo, v_hi) == pytest.approx((0.9, 1.1))
    assert (w_lo, w_hi) == pytest.approx((-0.3, 0.3))
    assert dwa.window(0.0, 2.5)[:2] == pytest.approx((0.0, 0.1))  # eq 14 clips at v_min
    assert dwa.window(0.0, 2.5)[3] == pytest.approx(2.5)
    v, w = dwa.sample(1.0, 0.0)
    assert v.size == 9 * 21 and np.any(w == 0.0)


def _rollouts_with_dfree(dwa, v, d_free):
    scan = scan_for(open_context(), (5.0, 5.0, 0.0))
    r = dwa.evaluate((5.0, 5.0, 0.0), v, np.zeros_like(v), scan)
    t_hit = np.where(v > 0, d_free / np.maximum(v, 1e-9), np.inf)
    return replace(r, d_free=np.full_like(v, d_free), t_hit=t_hit)


def test_admissible_velocity_eq15():
    """d_free = 1 m with a_brake = 1: u <= sqrt(2) = 1.414 (literal), 1.318 with reaction."""
    ctx = open_context()
    v = np.linspace(0.0, 2.0, 2001)
    dwa = DynamicWindowController(angular_admissibility=False, reaction=False)
    dwa.reset(ctx)
    ok = dwa.admissible(_rollouts_with_dfree(dwa, v, 1.0))
    assert v[ok].max() == pytest.approx(math.sqrt(2.0), abs=1e-3)
    dwa_r = DynamicWindowController(angular_admissibility=False)
    dwa_r.reset(ctx)
    ok_r = dwa_r.admissible(_rollouts_with_dfree(dwa_r, v, 1.0))
    assert v[ok_r].max() == pytest.approx(-0.1 + math.sqrt(0.01 + 2.0), abs=1e-3)
    assert v[ok_r].max() <= 1.414


def test_d_free_is_arc_length_to_contact():
    occ = np.zeros((10, 20), dtype=bool)
    occ[:, 7] = True  # wall face at x = 7; inflated front reaches it after 1.6 m
    ctx = make_context(occ, start=(5.0, 5.0, 0.0))
    dwa = DynamicWindowController()
    dwa.reset(ctx)
    v = np.array([1.0, 2.0])
    r = dwa.evaluate((5.0, 5.0, 0.0), v, np.zeros(2), scan_for(ctx, (5.0, 5.0, 0.0)))
    # the last sample before the contact: never past it, at most one sample (v * 0.1 m) short
    assert np.all(r.d_free <= 1.6 + 0.01)
    assert np.all(r.d_free >= 1.6 - v * 0.1 - 0.01)
    assert dwa.admissible(r).tolist() == [True, False]


def test_no_obstacles_target_ahead_accelerates_straight():
    ctx = open_context(40, 10)
    dwa = DynamicWindowController()
    dwa.reset(ctx)
    for u_c in (0.0, 0.5, 1.95):
        d = dwa.compute((5.0, 5.0, 0.0), (u_c, 0.0), (35.0, 5.0), scan_for(ctx, (5.0, 5.0, 0.0)))
        assert d.v == pytest.approx(min(u_c + 1.0 * 0.1, 2.0))
        assert abs(d.w) < 1e-9
        assert d.trajectory.shape == (21, 2)
        assert set(d.breakdown) == {"heading", "clearance", "velocity"}


def test_turns_towards_target_on_the_left():
    ctx = open_context()
    dwa = DynamicWindowController()
    dwa.reset(ctx)
    d = dwa.compute((5.0, 5.0, 0.0), (0.5, 0.0), (5.0, 8.0), scan_for(ctx, (5.0, 5.0, 0.0)))
    assert d.w > 0.2


def test_closed_loop_never_touches_a_robot_ahead():
    """Ideal drive, DWA each 0.1 s: the footprint never touches the parked robot ahead."""
    ctx = open_context()
    dwa = DynamicWindowController()
    dwa.reset(ctx)
    obstacle = (8.0, 5.1, 0.3)
    x, y, th, v, w = 3.0, 5.0, 0.0, 1.0, 0.0
    min_clear = np.inf
    for _ in range(150):
        d = dwa.compute((x, y, th), (v, w), (15.0, 5.0), scan_for(ctx, (x, y, th), [obstacle]))
        v, w = d.v, d.w
        x, y, th = (float(a) for a in unicycle_step(x, y, th, v, w, 0.1))
        pts = obstacle[:2] + 0.3 * np.stack([np.cos(ANGLES), np.sin(ANGLES)], axis=1)
        clear = rectangle_point_distance(np.array(x), np.array(y), np.array(th), pts, 0.35, 0.25)
        min_clear = min(min_clear, float(clear))
    assert min_clear > 0.0
    assert x > 3.5  # it moved (then passed the robot or stopped in front of it)


def test_empty_admissible_set_brakes_then_rotates():
    occ = np.zeros((10, 20), dtype=bool)
    occ[:, 6] = True  # wall 0.65 m in front of the footprint
    ctx = make_context(occ, start=(5.0, 5.0, 0.0))
    dwa = DynamicWindowController()
    dwa.reset(ctx)
    pose = (5.0, 5.0, 0.0)
    scan = scan_for(ctx, pose)
    d = dwa.compute(pose, (2.0, 0.0), (15.0, 5.0), scan)
    assert d.recovery == "brake" and d.n_admissible == 0
    assert d.v == pytest.approx(1.9)
    for _ in range(25):  # standing still in front of the wall with the target behind it
        d = dwa.compute(pose, (0.0, 0.0), (15.0, 5.0), scan)
    # facing the target, blocked by the floor plan alone: it turns to a heading it can drive
    # out along (away from the wall)
    assert d.recovery == "align" and d.v == 0.0 and abs(d.w) > 0


def test_normalisation_modes():
    t = np.array([1.0, 2.0, 3.0, 100.0])
    m = np.array([True, True, True, False])
    assert normalise(t, m, "minmax") == pytest.approx([0.0, 0.5, 1.0, 0.0])
    assert normalise(t, m, "sum") == pytest.approx([1 / 6, 2 / 6, 3 / 6, 0.0])


def test_smoothing_and_config_errors():
    ctx = open_context(40, 10)
    dwa = DynamicWindowController(smoothing=True, normalisation="sum")
    dwa.reset(ctx)
    d = dwa.compute((5.0, 5.0, 0.0), (1.0, 0.0), (35.0, 5.0), scan_for(ctx, (5.0, 5.0, 0.0)))
    assert d.v > 1.0 and abs(d.w) < 0.2
    with pytest.raises(ConfigError, match="normalisation"):
        DynamicWindowController(normalisation="softmax")
    with pytest.raises(ConfigError, match="critic"):
        DynamicWindowController(weights={"nonexistent": 1.0})


def test_critic_registry_and_monotonicity():
    assert {"heading", "clearance", "velocity", "path_distance", "goal_distance"} <= set(CRITICS)
    with pytest.raises(ConfigError):
        make_critic("nope")
    ctx = open_context()
    dwa = DynamicWindowController()
    dwa.reset(ctx)
    v = np.full(3, 1.0)
    w = np.array([0.0, 0.3, -0.3])
    r = dwa.evaluate((5.0, 5.0, 0.0), v, w, scan_for(ctx, (5.0, 5.0, 0.0)))
    cc = CriticContext(np.array([15.0, 5.0]), ctx.robot.limits)
    h = make_critic("heading").score(r, cc)
    assert h[0] > h[1] and h[0] > h[2] and h[0] == pytest.approx(math.pi)
    capped = CriticContext(np.array([15.0, 5.0]), ctx.robot.limits, speed_cap=0.5)
    scan = scan_for(ctx, (5.0, 5.0, 0.0))
    r2 = dwa.evaluate((5.0, 5.0, 0.0), np.array([0.2, 0.5, 0.9]), np.zeros(3), scan)
    vel = make_critic("velocity").score(r2, capped)
    assert vel[1] > vel[0] and vel[1] > vel[2]


def test_numba_and_numpy_backends_agree_on_candidate_scores():
    from baselines.local_controllers.aco_weights import GapPheromoneWeights

    occ = np.zeros((12, 20), dtype=bool)
    occ[7:9, 6:12] = True
    ctx = make_context(occ, start=(3.0, 6.0, 0.2), goal=(18.0, 6.0))
    pose = (3.0, 6.0, 0.2)
    scan = scan_for(ctx, pose, circles=[(5.0, 5.5, 0.3), (4.0, 7.5, 0.25)])
    vel = np.tile([-0.8, 0.1], (len(scan.dynamic_points), 1))
    scan = replace(scan, dynamic_velocities=vel)
    out = []
    for backend in ("numba", "numpy"):
        d = DynamicWindowController(
            backend=backend, weight_adapter=GapPheromoneWeights(), inflation_rate=0.05
        )
        d.reset(ctx)
        v, w = d.sample(1.0, 0.1)
        r = d.evaluate(pose, v, w, scan)
        crit = CriticContext(np.array([8.0, 6.0]), ctx.robot.limits)
        scores = {k: c.score(r, crit) for k, c in d.critics.items()}
        dec = d.compute(pose, (1.0, 0.1), (8.0, 6.0), scan)
        out.append((r, scores, dec))
    (r1, s1, d1), (r2, s2, d2) = out
    assert np.isfinite(r1.t_hit).any()  # the scene has contacts to agree on
    for a in ("x", "y", "theta", "clearance", "t_hit", "d_free", "t_hit_dynamic"):
        np.testing.assert_allclose(getattr(r1, a), getattr(r2, a), atol=1e-9)
    assert np.isfinite(r1.t_hit_dynamic).any()
    # the kernel's dynamic clearance is exact below DYN_EXACT (0.5 m)
    low = np.minimum(r2.min_dynamic_clearance, 0.5)
    np.testing.assert_allclose(np.minimum(r1.min_dynamic_clearance, 0.5), low, atol=1e-9)
    for k in s1:
        np.testing.assert_allclose(s1[k], s2[k], atol=1e-9)
    assert (d1.v, d1.w) == pytest.approx((d2.v, d2.w))


def test_moving_points_are_predicted_along_their_velocity():
    ctx = open_context()
    pose = (5.0, 5.0, 0.0)
    scan = scan_for(ctx, pose, circles=[(9.0, 5.0, 0.3)])
    d = DynamicWindowController()
    d.reset(ctx)
    v, w = np.array([1.0]), np.array([0.0])
    still = d.evaluate(pose, v, w, scan)
    oncoming = replace(scan, dynamic_velocities=np.tile([-1.5, 0.0], (len(scan.dynamic_points), 1)))
    moving = d.evaluate(pose, v, w, oncoming)
    assert not np.isfinite(still.t_hit[0])  # 2 m of travel stops short of the point at 8.7 m
    assert moving.t_hit[0] < 2.0  # the oncoming robot closes the gap within the horizon


def test_min_span_keeps_small_clearance_differences_small():
    mask = np.ones(3, dtype=bool)
    c = np.array([0.51, 0.55, 0.59])
    assert normalise(c, mask, "minmax")[2] == pytest.approx(1.0)
    assert normalise(c, mask, "minmax", 0.3)[2] == pytest.approx(0.08 / 0.3)


def _oncoming(ctx, pose, centre, vel):
    scan = scan_for(ctx, pose, circles=[(*centre, 0.3)])
    return replace(scan, dynamic_velocities=np.tile(vel, (len(scan.dynamic_points), 1)))


def test_dynamic_ttc_removes_candidates_that_reach_a_moving_obstacle():
    """Eq 15 lets a fast candidate approach an oncoming robot (it could brake); the TTC rule not."""
    ctx = open_context()
    pose = (5.0, 5.0, 0.0)
    scan = _oncoming(ctx, pose, (8.0, 5.0), (-1.5, 0.0))  # 2.3 m ahead, closing at 1.5 m/s
    plain = DynamicWindowController(dynamic_inflation=0.1)
    ttc = DynamicWindowController(dynamic_inflation=0.1, dynamic_ttc=1.5)
    for d in (plain, ttc):
        d.reset(ctx)
    r = ttc.evaluate(pose, *ttc.sample(1.0, 0.0), scan)
    assert np.isfinite(r.t_hit_dynamic).all() and (r.t_hit_dynamic < 1.5).any()
    np.testing.assert_array_equal(np.isfinite(r.t_hit_dynamic), np.isfinite(r.t_hit))
    a = plain.compute(pose, (1.0, 0.0), (15.0, 5.0), scan)
    b = ttc.compute(pose, (1.0, 0.0), (15.0, 5.0), scan)
    assert b.n_admissible < a.n_admissible
    assert b.v < a.v or b.recovery == "brake"
    # a static shelf in the same place does not trigger the rule (only dynamic points do)
    occ = np.zeros((10, 20), dtype=bool)
    occ[4:6, 6] = True
    sctx = make_context(occ, start=pose)
    s = DynamicWindowController(dynamic_ttc=1.5)
    s.reset(sctx)
    rs = s.evaluate(pose, *s.sample(1.0, 0.0), scan_for(sctx, pose))
    assert not np.isfinite(rs.t_hit_dynamic).any() and np.isfinite(rs.t_hit).any()


def test_dynamic_ttc_stops_creeping_into_a_robot_in_contact():
    """Two robots nose to nose (inside the margin): the robot never drives towards the other."""
    ctx = open_context()
    pose = (5.0, 5.0, 0.0)
    scan = scan_for(ctx, pose, circles=[(5.75, 5.0, 0.35)])  # 0.05 m in front of the bumper
    d = DynamicWindowController(dynamic_inflation=0.1, dynamic_ttc=1.5)
    d.reset(ctx)
    for _ in range(40):
        dec = d.compute(pose, (0.0, 0.0), (15.0, 5.0), scan)
        assert dec.v == 0.0  # never drives into it
        if dec.recovery in ("rotate", "wait"):
            break
    r = d.evaluate(pose, np.array([0.05, 0.0]), np.array([0.0, 0.0]), scan)
    assert r.t_hit_dynamic[0] < 1.5 and not np.isfinite(r.t_hit_dynamic[1])  # creep vs stand


def test_rotation_in_place_avoids_sweeping_into_a_dynamic_obstacle():
    ctx = open_context()
    pose = (5.0, 5.0, 0.0)
    d = DynamicWindowController(dynamic_ttc=1.5, yield_probability=0.0)
    d.reset(ctx)
    # the target is on the left; a robot beside the front-left corner: turn right instead
    scan = scan_for(ctx, pose, circles=[(5.2, 5.6, 0.2)])
    r = d.evaluate(pose, np.zeros(1), np.zeros(1), scan)
    dec = d._escape(pose, 0.0, (5.0, 9.0), r, d.weights, 0, scan)
    assert dec.recovery == "rotate" and dec.w < 0
    # a robot beside each front corner: a standing robot (yield_probability 0) waits
    d.reset(ctx)
    scan = scan_for(ctx, pose, circles=[(5.2, 5.6, 0.2), (5.2, 4.4, 0.2)])
    dec = d._escape(pose, 0.0, (5.0, 9.0), r, d.weights, 0, scan)
    assert dec.recovery == "wait" and dec.v == 0.0 and dec.w == 0.0


def _spin_until(d, ctx, pose, target, steps, scan_circles=None):
    """Closed loop of decisions from rest, integrating (v, ω) exactly: [(pose, decision)]."""
    x, y, th = pose
    v = w = 0.0
    out = []
    for _ in range(steps):
        dec = d.compute((x, y, th), (v, w), target, scan_for(ctx, (x, y, th), scan_circles))
        v, w = dec.v, dec.w
        x, y, th = (float(a) for a in unicycle_step(x, y, th, v, w, 0.1))
        out.append(((x, y, th), dec))
    return out


def test_stall_turn_beside_a_shelf_corner_turns_the_free_way_until_it_faces_the_target():
    """Target on the left, a shelf corner just above the front-left corner: the left turn would
    sweep into it, so the robot turns right (the long way round) and keeps turning until it
    faces the target; one step of turning would be undone by the heading term."""
    res = 0.1
    occ = np.zeros((100, 200), dtype=bool)
    occ[54:65, 52:60] = True  # x in [5.2, 6.0], y in [5.4, 6.5]
    grid = OccupancyGrid(occ, res)
    layout = Layout("corner", grid, np.zeros((0, 2), dtype=np.int64))
    ctx = EpisodeContext(
        "robot_0", layout, (5.0, 5.0, 0.0), (5.0, 9.0), RobotConfig(), LidarConfig(n_rays=64),
        ANGLES, 0.1, 0.3,
    )  # fmt: skip
    d = DynamicWindowController(field_resolution=0.05)
    d.reset(ctx)
    pose = (5.0, 5.0, 0.0)
    scan = scan_for(ctx, pose)
    r = d.evaluate(pose, np.zeros(1), np.zeros(1), scan)
    assert d.turn_clear(pose, np.array([0.3, -0.3]), scan).tolist() == [False, True]
    dec = d._escape(pose, 0.0, (5.0, 9.0), r, d.weights, 0, scan)
    assert dec.recovery == "rotate" and dec.w < 0  # the free way
    # in open space the escape turn is committed: one direction until it faces the target
    ctx = open_context()
    d = DynamicWindowController()
    d.reset(ctx)
    x, y, th, w_c = 5.0, 5.0, 0.0, 0.0
    target = (5.0 - 4.0 * math.cos(0.6), 5.0 + 4.0 * math.sin(0.6))  # 2.54 rad to the left
    turns = []
    for _ in range(80):
        scan = scan_for(ctx, (x, y, th))
        dec = d._escape((x, y, th), w_c, target, r, d.weights, 0, scan)
        if dec is None:
            break
        turns.append(dec.w)
        x, y, th = (float(a) for a in unicycle_step(x, y, th, 0.0, dec.w, 0.1))
        w_c = dec.w
    assert dec is None, "the escape turn never ended"
    assert len(turns) > 5 and all(w > 0 for w in turns)
    bearing = math.atan2(target[1] - y, target[0] - x) - th
    assert abs(math.remainder(bearing, 2 * math.pi)) < d.turn_done + 0.3


def test_dynamic_ttc_lets_a_robot_move_away_from_one_right_behind_it():
    """Standing still already 'reaches' a robot touching the rear (its margin grows with the
    prediction time): driving away must stay allowed, not brake forever."""
    ctx = open_context()
    pose = (5.0, 5.0, 0.0)
    d = DynamicWindowController(dynamic_ttc=1.5, dynamic_inflation=0.1, inflation_rate=0.05)
    d.reset(ctx)
    scan = scan_for(ctx, pose, circles=[(4.35, 5.0, 0.25)])  # its surface 0.05 m behind the rear
    dec = d.compute(pose, (0.0, 0.0), (15.0, 5.0), scan)
    assert dec.recovery is None and dec.v > 0.0 and dec.n_admissible > 0
    # an oncoming robot: driving at it reaches it sooner than standing still, so it stays out
    scan = _oncoming(ctx, pose, (6.0, 5.0), (-1.0, 0.0))
    r = d.evaluate(pose, *d.sample(1.0, 0.0), scan)  # driving at 1 m/s: 0.9-1.1 m/s reachable
    safe = d._dynamic_safe(pose, r, scan)
    assert not safe[np.abs(r.w) < 1e-9].any()


def test_boxed_in_robots_draw_who_yields_and_force_a_turn_after_repeated_standoffs():
    ctx = open_context()
    pose = (5.0, 5.0, 0.0)
    boxed = [(5.2, 5.6, 0.2), (5.2, 4.4, 0.2), (5.75, 5.0, 0.2)]  # both corners and ahead
    modes = set()
    for seed in range(8):  # the draw differs between generators
        d = DynamicWindowController(dynamic_ttc=1.5)
        d.reset(ctx)
        d.escape.rng = np.random.default_rng(seed)
        scan = scan_for(ctx, pose, circles=boxed)
        r = d.evaluate(pose, np.zeros(1), np.zeros(1), scan)
        d._escape(pose, 0.0, (5.0, 9.0), r, d.weights, 0, scan)
        modes.add(d.escape.mode)
    assert modes == {"yield", "stand"}
    d = DynamicWindowController(dynamic_ttc=1.5, yield_probability=0.0, force_after=2)
    d.reset(ctx)
    recov = [dec.recovery for _, dec in _spin_until(d, ctx, pose, (5.0, 9.0), 200, boxed)]
    assert "wait" in recov and "force" in recov
    assert recov.index("force") > recov.index("wait")  # only after standing did not help
    with pytest.raises(ConfigError, match="yield_probability"):
        DynamicWindowController(yield_probability=1.5)


def test_dynamic_brake_caps_speed_before_an_obstacle_ahead():
    ctx = open_context()
    pose = (5.0, 5.0, 0.0)
    d = DynamicWindowController(dynamic_brake=True)
    d.reset(ctx)
    free = scan_for(ctx, pose)
    assert d.brake_speed(pose, free) == math.inf
    ahead = scan_for(ctx, pose, circles=[(7.0, 5.0, 0.3)])  # gap 1.7 - 0.4 - 0.4 = 0.9 m
    assert d.brake_speed(pose, ahead) == pytest.approx(math.sqrt(2 * 0.9), abs=0.05)
    beside = scan_for(ctx, pose, circles=[(6.0, 6.4, 0.3)])  # out of the corridor
    assert d.brake_speed(pose, beside) == math.inf
    closing = _oncoming(ctx, pose, (7.0, 5.0), (-1.0, 0.0))
    assert d.brake_speed(pose, closing) == pytest.approx(math.sqrt(0.9), abs=0.05)
    dec = d.compute(pose, (2.0, 0.0), (15.0, 5.0), closing)
    assert dec.v <= 1.9 + 1e-9  # braking from 2 m/s
    with pytest.raises(ConfigError):
        DynamicWindowController(dynamic_ttc=0.0)


def test_decisions_report_their_mode_and_predicted_clearance():
    """The diagnostics hook: every decision names its mode and the clearance it predicted."""
    occ = np.zeros((10, 20), dtype=bool)
    occ[:, 6] = True  # wall 0.65 m in front of the footprint
    ctx = make_context(occ, start=(5.0, 5.0, 0.0))
    dwa = DynamicWindowController()
    dwa.reset(ctx)
    pose = (5.0, 5.0, 0.0)
    d = dwa.compute(pose, (0.0, 0.0), (5.0, 2.0), scan_for(ctx, pose))
    assert d.mode in ("dwa", "turn_in_place") and d.predicted_clearance is not None
    assert d.predicted_clearance > 0.0
    d = dwa.compute(pose, (2.0, 0.0), (15.0, 5.0), scan_for(ctx, pose))
    assert d.mode == "brake" and d.predicted_clearance < 0.0  # braking from 2 m/s: contact
    assert dwa.last is d


def _wall_beside(weights, floor):
    """A shelf face 0.2 m beside the inflated footprint, the target beyond it (up and ahead)."""
    occ = np.zeros((10, 20), dtype=bool)
    occ[6, :] = True  # face at y = 6; the inflated top edge at y = 5.8
    ctx = make_context(occ, start=(5.0, 5.5, 0.0))
    dwa = DynamicWindowController(weights=weights, clearance_floor=floor)
    dwa.reset(ctx)
    pose = (5.0, 5.5, 0.0)
    return dwa.compute(pose, (0.8, 0.0), (9.0, 6.6), scan_for(ctx, pose))


def test_clearance_floor_cannot_be_traded_away_by_the_weights():
    """Heading-only weights steer as close to the shelf as eq 15 allows; with the clearance
    floor the chosen command keeps min(floor, clearance now) whatever the weights."""
    for weights in ({"heading": 1.0}, {"heading": 0.25, "clearance": 0.60, "velocity": 0.15}):
        d = _wall_beside(weights, 0.1)
        assert d.recovery is None and d.predicted_clearance >= 0.1 - 1e-9
    d = _wall_beside({"heading": 1.0}, 0.0)
    assert d.predicted_clearance < 0.1  # without the floor the heading term trades it away
    with pytest.raises(ConfigError, match="clearance_floor"):
        DynamicWindowController(clearance_floor=-0.1)


def _box_outline(x0, y0, x1, y1, step=0.01):
    """Points every ``step`` on the outline of the box [x0, x1] x [y0, y1]."""
    xs, ys = np.arange(x0, x1 + 1e-9, step), np.arange(y0, y1 + 1e-9, step)
    return np.concatenate(
        [np.stack([xs, np.full_like(xs, y0)], 1), np.stack([xs, np.full_like(xs, y1)], 1),
         np.stack([np.full_like(ys, x0), ys], 1), np.stack([np.full_like(ys, x1), ys], 1)]
    )  # fmt: skip


def test_escape_never_sweeps_the_footprint_into_the_floor_plan():
    """In front of a 1 m passage between two shelves (a one-cell kink), stalled robots at poses
    where one or both turns in place would touch: every escape command (turn, forced turn,
    yield) keeps the exact 0.7 x 0.5 m footprint off the shelves over its whole sweep, the
    rotation's braking included (ideal drive, checked every 0.02 s)."""
    res = 0.1
    occ = np.zeros((100, 120), dtype=bool)
    occ[60:70, :50] = True  # shelf x < 5, y in [6, 7]
    occ[60:70, 60:] = True  # shelf x > 6: the passage is x in [5, 6]
    grid = OccupancyGrid(occ, res)
    layout = Layout("kink", grid, np.zeros((0, 2), dtype=np.int64))
    shelves = np.concatenate([_box_outline(0.0, 6.0, 5.0, 7.0), _box_outline(6.0, 6.0, 12.0, 7.0)])
    lim = RobotConfig().limits
    modes = set()
    for x0, th0 in [(4.6, 1.57), (6.4, 1.57), (4.9, 1.3), (6.1, 1.9), (4.75, 1.57)]:
        pose = (x0, 5.57, th0)
        ctx = EpisodeContext(
            "robot_0", layout, pose, (5.5, 9.0), RobotConfig(), LidarConfig(n_rays=64),
            ANGLES, 0.1, 0.3,
        )  # fmt: skip
        d = DynamicWindowController(field_resolution=0.05, stall_time=0.3, force_after=0)
        d.reset(ctx)
        x, y, th = pose
        v = w = 0.0
        for _ in range(80):
            dec = d.compute((x, y, th), (v, w), (5.5, 7.5), scan_for(ctx, (x, y, th)))
            modes.add(dec.mode)
            v, w = lim.clamp_command(v, w, dec.v, dec.w, 0.1)
            for k in range(1, 6):  # the executed step, sampled
                p = [np.array(float(c)) for c in unicycle_step(x, y, th, v, w, 0.02 * k)]
                gap = rectangle_point_distance(*p, shelves, 0.35, 0.25)
                assert gap > 0.0, f"footprint touches a shelf at {p} ({dec.mode})"
            x, y, th = (float(a) for a in unicycle_step(x, y, th, v, w, 0.1))
    assert any(m.startswith("escape:") for m in modes)


def test_field_is_read_bilinearly_and_both_backends_read_it_alike():
    """Along a shelf face the signed field is linear in the distance: the bilinear read is exact
    where the nearest sample was off by up to half a sample; kernel and reference agree."""
    occ = np.zeros((10, 20), dtype=bool)
    occ[:, 7] = True  # face at x = 7
    field = static_distance_field(OccupancyGrid(occ), 0.05, signed=True)
    d = np.array([0.013, 0.2, -0.02, 0.6])
    x, y = 7.0 - d, np.full(4, 5.01)
    assert field_at(field, x, y) == pytest.approx(d, abs=1e-6)
    assert np.abs(field.query(x, y) - d).max() > 0.01  # nearest sample
    rng = np.random.default_rng(0)
    px, py = rng.uniform(-2.0, 23.0, 500), rng.uniform(-2.0, 13.0, 500)  # some outside
    vals = kernels.as_float_field(field.values)
    ox, oy, res = float(field.origin[0]), float(field.origin[1]), float(field.resolution)
    pairs = zip(px.tolist(), py.tolist(), strict=True)
    fast = [kernels._field(vals, ox, oy, res, a, b) for a, b in pairs]
    assert np.asarray(fast) == pytest.approx(field_at(field, px, py), abs=1e-6)
