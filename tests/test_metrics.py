"""Metrics of docs/algorithms.md §4 on hand-built trajectories."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from acodwa_env import geometry
from acodwa_env import metrics as m
from acodwa_env.grid import OccupancyGrid
from baselines.evaluation.recorder import AgentTrack, plan_fields, robot_row


def straight(x0, y0, x1, y1, step=0.05, theta=None):
    n = max(2, round(math.hypot(x1 - x0, y1 - y0) / step) + 1)
    t = np.linspace(0, 1, n)
    th = math.atan2(y1 - y0, x1 - x0) if theta is None else theta
    return np.stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0), np.full(n, th)], axis=1)


def polyline_poses(points, step=0.05):
    segs = [straight(*a, *b, step=step) for a, b in itertools.pairwise(points)]
    return np.concatenate([segs[0]] + [s[1:] for s in segs[1:]])


# ---------------------------------------------------------------- collisions
def test_events_and_contact_time():
    assert m.count_events([0, 1, 0, 0, 2, 0]) == 3
    assert m.contact_time([False, True, True, False, True], 0.1) == pytest.approx(0.3)


def test_near_misses_debounced_and_contact_excluded():
    dt = 0.1
    far, close = 1.0, 0.05
    # two close approaches separated by 0.1 s (< 0.2 s debounce) are one near miss
    clear = [far, close, close, far, close, far, far, far]
    contact = [False] * len(clear)
    assert m.near_misses(clear, contact, dt) == 1
    # separated by 0.3 s they are two
    clear = [far, close, far, far, far, close, far]
    assert m.near_misses(clear, [False] * len(clear), dt) == 2
    # an approach that ends in contact is a collision, not a near miss
    clear = [far, close, 0.0, far, far, far, close, far, far]
    contact = [False, False, True, False, False, False, False, False, False]
    assert m.near_misses(clear, contact, dt) == 1
    assert m.near_misses([far] * 5, [False] * 5, dt) == 0


# ---------------------------------------------------------------- path length
def test_path_length_and_grid_length():
    poses = polyline_poses([(0, 0), (3, 0), (3, 4)])
    assert geometry.path_length(poses) == pytest.approx(7.0)
    assert geometry.path_length([(0, 0), (1, 1), (2, 1)], 0.5) == pytest.approx(
        0.5 * (math.sqrt(2) + 1)
    )
    with pytest.raises(ValueError, match="NaN"):
        geometry.path_length([[0, 0], [np.nan, 1]])


def test_optimal_length_on_grid_with_wall():
    occ = np.zeros((5, 5), dtype=bool)
    occ[0:4, 2] = True  # wall in column 2, open at the top row
    grid = OccupancyGrid(occ)
    lstar = m.optimal_length(grid, (0.5, 0.5), (4.5, 0.5))
    _path, ref = grid.astar((0, 0), (4, 0))
    assert lstar == pytest.approx(ref)
    assert lstar > 4.0  # the detour
    occ2 = occ.copy()
    occ2[4, 2] = True
    assert math.isnan(m.optimal_length(OccupancyGrid(occ2), (0.5, 0.5), (4.5, 0.5)))


# ---------------------------------------------------------------- turns
GRID_PATHS = [
    [(0, 0), (1, 0), (2, 0), (3, 0)],  # straight: 0
    [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)],  # one 90° turn
    [(0, 0), (1, 1), (2, 2), (3, 2), (4, 2)],  # one 45° turn
    [(0, 0), (1, 0), (2, 1), (3, 1), (4, 2), (5, 2)],  # zig-zag: 4
    [(0, 0), (1, 0), (2, 0), (1, 0), (0, 0)],  # U-turn counts once
    [(0, 0), (0, 1), (1, 2), (2, 2), (3, 1), (3, 0), (4, 0)],  # mixed: 5
]


@pytest.mark.parametrize("cells", GRID_PATHS)
def test_grid_path_rendered_as_polyline_gives_the_grid_turn_count(cells):
    grid_count = m.grid_turns(cells)
    pts = OccupancyGrid(np.zeros((6, 6), bool)).cells_to_world(cells)
    poses = polyline_poses([tuple(p) for p in pts], step=0.05)
    assert m.trajectory_turns(poses, merge_length=0.5).turns == grid_count


def test_grid_turns_expected_values():
    assert [m.grid_turns(c) for c in GRID_PATHS] == [0, 1, 1, 4, 1, 5]
    assert m.grid_turns([(0, 0), (0, 0), (1, 0), (1, 0), (2, 0)]) == 0  # waits are not turns


def test_wiggle_below_rdp_tolerance_is_not_a_turn():
    x = np.arange(0, 10, 0.05)
    y = 0.05 * np.sin(2 * np.pi * x / 0.8)  # DWA-like wiggle, 5 cm amplitude
    poses = np.stack([x, y, np.zeros_like(x)], axis=1)
    st = m.trajectory_turns(poses)
    assert st.turns == 0
    assert st.in_place_rotations == 0


def test_small_same_sign_bends_merge_into_one_turn():
    # three 15° bends 0.3 m apart: each below 30°, merged 45°
    pts = [(0.0, 0.0), (2.0, 0.0)]
    heading = 0.0
    for _ in range(3):
        heading += math.radians(15)
        last = pts[-1]
        pts.append((last[0] + 0.3 * math.cos(heading), last[1] + 0.3 * math.sin(heading)))
    last = pts[-1]
    pts.append((last[0] + 2 * math.cos(heading), last[1] + 2 * math.sin(heading)))
    vertices = np.asarray(pts)
    dpsi = m.polyline_heading_changes(vertices, merge_length=0.5)
    assert len(dpsi) == 1 and math.degrees(dpsi[0]) == pytest.approx(45.0)
    assert m.polyline_heading_changes(vertices, merge_length=0.1).size == 3


def test_in_place_rotation_heading_change_and_reversals():
    # drive 3 m east, rotate 90° on the spot, drive 3 m north, then turn right 90°, drive east
    a = straight(0, 0, 3, 0, theta=0.0)
    spin = np.stack([np.full(10, 3.0), np.zeros(10), np.linspace(0, math.pi / 2, 10)], axis=1)
    b = straight(3, 0, 3, 3, theta=math.pi / 2)
    c = straight(3, 3, 6, 3, theta=0.0)
    c[:20, 2] = np.linspace(math.pi / 2, 0.0, 20)  # the right turn is driven over 1 m
    st = m.trajectory_turns(np.concatenate([a, spin, b, c]))
    assert st.turns == 2
    assert st.in_place_rotations == 1
    assert st.heading_change == pytest.approx(math.pi, abs=0.1)
    assert st.reversals == 1  # left then right
    # a stationary jitter of ±10° is not a rotation
    jitter = np.stack([np.zeros(20), np.zeros(20), np.radians(10) * (-1) ** np.arange(20)], 1)
    assert m.in_place_rotations(jitter) == 0


def test_rdp_keeps_corners_and_drops_collinear_points():
    pts = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 2]], float)
    out = m.rdp(pts, 0.15)
    np.testing.assert_allclose(out, [[0, 0], [2, 0], [2, 2]])
    res = geometry.resample_polyline(pts, 0.1)
    assert len(res) == 41 and np.allclose(res[-1], [2, 2])


# ---------------------------------------------------------------- success, time, throughput
def test_success_time_censoring_and_throughput():
    assert m.first_arrival_index([False, False, True, True]) == 2
    assert m.first_arrival_index([False, False]) is None
    assert m.within_tolerance((1.0, 1.0), (1.2, 1.2), 0.3)
    assert not m.within_tolerance((1.0, 1.0), (1.3, 1.3), 0.3)
    assert m.censored_time(12.5, 60.0) == 12.5
    assert m.censored_time(None, 60.0) == 60.0  # failures are censored, never dropped
    assert m.throughput_per_minute(6, 120.0) == pytest.approx(3.0)


def test_timing_mean_and_p95():
    mean, p95 = m.timing_ms(np.arange(1, 101) * 1e-3)
    assert mean == pytest.approx(50.5)
    assert p95 == pytest.approx(95.05)
    assert all(math.isnan(v) for v in m.timing_ms([]))


# ---------------------------------------------------------------- convergence
def test_convergence_and_stagnation():
    trace = [50, 48, 48, 45, 45, 45, 44.9999999999, 45, 45] + [44.0] * 60
    assert m.convergence_iteration(trace) == 10
    assert m.stagnation_iteration(trace, window=50) == 10
    # a plateau of only 3 iterations is not stagnation with W = 3+
    assert m.stagnation_iteration([5, 4, 4, 4, 3], window=3) is None
    assert m.stagnation_iteration([5, 4, 4, 4, 4, 3], window=3) == 2
    assert m.convergence_iteration([7.0]) == 1
    assert m.convergence_iteration([math.inf, math.inf]) is None
    np.testing.assert_array_equal(m.best_so_far([5, 7, np.nan, 3, 4]), [5, 5, 5, 3, 3])


# ---------------------------------------------------------------- one robot row
def test_robot_row_from_a_hand_built_track():
    occ = np.zeros((6, 6), dtype=bool)
    grid = OccupancyGrid(occ)
    poses = polyline_poses([(0.5, 0.5), (4.5, 0.5), (4.5, 4.5)], step=0.2)
    tr = AgentTrack()
    n = len(poses)
    tr.poses = list(poses)
    tr.times = [0.1 * k for k in range(n)]
    steps = n - 1
    tr.collisions = {"robot": [0] * steps, "static": [0] * steps, "obstacle": [0] * steps}
    tr.collisions["robot"][3] = 1
    tr.in_contact = {t: [False] * steps for t in ("robot", "static", "obstacle")}
    tr.in_contact["robot"][3] = tr.in_contact["robot"][4] = True
    tr.min_clearance = [1.0] * steps
    tr.reached = [False] * (steps - 1) + [True]
    tr.tasks_completed = 1
    stats = {"cells": [(0, 0), (4, 0), (4, 4)], "length": 8.0, "trace": [9.0, 8.0, 8.0]}
    stats |= {"wall_time": 0.2, "step_times": [0.001, 0.003]}
    row = robot_row(
        tr,
        start=(0.5, 0.5, 0),
        goal=(4.5, 4.5),
        grid=grid,
        dt=0.1,
        t_max=60,
        inflation=0.25,
        v_max=2.0,
        stats=stats,
    )
    assert row["success"] and not row["collision_free_success"] and not row["timeout"]
    assert row["collisions_robot"] == 1 and row["collisions_total"] == 1
    assert row["contact_time_robot"] == pytest.approx(0.2)
    assert row["path_length"] == pytest.approx(8.0)
    assert row["optimal_length"] == pytest.approx(4 * math.sqrt(2))
    assert row["path_ratio"] == pytest.approx(8.0 / (4 * math.sqrt(2)))
    assert row["turns"] == 1
    assert row["time_to_goal"] == pytest.approx(0.1 * steps)
    assert row["throughput_per_min"] == pytest.approx(1.0)
    assert row["spl"] == pytest.approx(4 * math.sqrt(2) / 8.0)
    assert row["barn_score"] == pytest.approx(0.5)  # 4 s < 2 OT = 5.66 s: clipped
    assert row["events_per_task"] == 1.0 and row["events_per_100m"] == pytest.approx(12.5)
    assert row["events_per_robot_hour"] == pytest.approx(3600 / (0.1 * steps))
    assert row["deadlock_time"] == 0.0 and row["robot_time"] == pytest.approx(0.1 * steps)
    assert row["plan_turns"] == 1 and row["convergence_iter"] == 2
    assert row["step_time_mean_ms"] == pytest.approx(2.0)
    assert plan_fields(None) == {}


# ---------------------------------------------------------------- normalised metrics
def test_contact_rates_per_task_distance_and_robot_hour():
    assert m.events_per_task(3, 2) == pytest.approx(1.5)
    assert math.isnan(m.events_per_task(3, 0))  # no task completed: undefined, not 0 or inf
    assert m.events_per_100m(2, 50.0) == pytest.approx(4.0)
    assert math.isnan(m.events_per_100m(1, 0.0))
    assert m.events_per_robot_hour(1, 1800.0) == pytest.approx(2.0)
    assert m.events_per_robot_hour(0, 60.0) == 0.0


def test_spl_weights_success_by_the_path_ratio():
    assert m.spl(True, 10.0, 12.5) == pytest.approx(0.8)
    assert m.spl(True, 10.0, 9.7) == pytest.approx(1.0)  # arrival within tolerance: capped at 1
    assert m.spl(False, 10.0, 10.0) == 0.0
    assert math.isnan(m.spl(True, math.nan, 10.0))


def test_barn_score_clips_the_time_to_two_and_eight_optimal_times():
    # L* = 10 m at 2 m/s: OT = 5 s
    assert m.barn_score(True, 20.0, 10.0, 2.0) == pytest.approx(5 / 20)  # 4 OT
    assert m.barn_score(True, 6.0, 10.0, 2.0) == pytest.approx(0.5)  # faster than 2 OT: 1/2
    assert m.barn_score(True, 100.0, 10.0, 2.0) == pytest.approx(1 / 8)  # slower than 8 OT
    assert m.barn_score(False, 6.0, 10.0, 2.0) == 0.0
    assert math.isnan(m.barn_score(True, 6.0, math.nan, 2.0))


def test_deadlock_time_counts_stuck_windows_only():
    dt = 0.1
    # 2 s driving at 1 m/s toward the goal, 12 s standing still, 2 s driving again
    d = np.concatenate([10 - np.arange(21) * 0.1, np.full(120, 8.0), 8 - np.arange(1, 21) * 0.1])
    active = np.ones(d.size, bool)
    # 12 s, plus the windows that reach up to 0.2 m into the driving on either side (0.2 s each)
    assert 12.0 <= m.deadlock_time(d, active, dt) <= 12.4 + 1e-9
    # a 4 s pause is shorter than the 5 s window: no deadlock
    d = np.concatenate([10 - np.arange(21) * 0.1, np.full(40, 8.0), 8 - np.arange(1, 60) * 0.1])
    assert m.deadlock_time(d, np.ones(d.size, bool), dt) == 0.0
    # creeping 0.1 m in 5 s is stuck; 0.3 m in 5 s is not
    creep = 10 - np.arange(101) * 0.002
    assert m.deadlock_time(creep, np.ones(101, bool), dt) == pytest.approx(10.0)
    assert m.deadlock_time(10 - np.arange(101) * 0.006, np.ones(101, bool), dt) == 0.0
    # standing on a reached goal (inactive) is not a deadlock
    still = np.full(101, 0.1)
    assert m.deadlock_time(still, np.zeros(101, bool), dt) == 0.0
    # a detour that gains nothing on the straight-line distance counts (documented)
    assert m.goal_distances([[0, 0, 0], [3, 4, 1]], (0, 0)).tolist() == [0.0, 5.0]
    with pytest.raises(ValueError, match="differ"):
        m.deadlock_time([1.0, 2.0], [True], dt)


def test_longest_stall_is_the_longest_stuck_stretch_alone():
    dt = 0.1
    drive = 10 - np.arange(21) * 0.1
    # 8 s standing, 2 s driving, 12 s standing: 20 s of deadlock, the longest stretch about 12 s
    back = 8 - np.arange(1, 21) * 0.1
    d = np.concatenate([drive, np.full(80, 8.0), back, np.full(120, 6.0), 6 - np.arange(21) * 0.1])
    active = np.ones(d.size, bool)
    assert 20.0 <= m.deadlock_time(d, active, dt) <= 20.8 + 1e-9
    assert 12.0 <= m.longest_stall(d, active, dt) <= 12.4 + 1e-9
    assert m.longest_stall(drive, np.ones(drive.size, bool), dt) == 0.0
    # standing on a reached goal is not a stall
    assert m.longest_stall(np.full(101, 0.1), np.zeros(101, bool), dt) == 0.0
    with pytest.raises(ValueError, match="dt must be positive"):
        m.longest_stall(d, active, 0.0)


def test_a_detour_round_a_wall_is_progress_along_the_floor_plan():
    from acodwa_env.grid import OccupancyGrid

    occ = np.zeros((12, 12), dtype=bool)  # [y, x], 1 m cells; a wall x = 6, y = 0..9
    occ[:10, 6] = True
    grid = OccupancyGrid(occ, resolution=1.0)
    goal = (8.5, 0.5)
    # the robot drives up beside the wall from (4.5, 0.5) to (4.5, 10.5) at 0.5 m/s: away from
    # the goal on the straight line, towards it along the floor plan (round the wall's top)
    y = 0.5 + 0.05 * np.arange(201)
    xy = np.column_stack([np.full(201, 4.5), y])
    planar = m.goal_distances(xy, goal)
    along = m.path_goal_distances(grid, xy, goal)
    assert along[0] > planar[0] + 5.0 and np.all(np.diff(along) < 0)
    active = np.ones(201, bool)
    dt = 0.1
    assert m.longest_stall(planar, active, dt) == pytest.approx(20.0)
    assert m.longest_stall(along, active, dt) == 0.0
    # standing still beside the wall is a stall either way
    still = np.repeat(xy[:1], 201, axis=0)
    assert m.longest_stall(m.path_goal_distances(grid, still, goal), active, dt) == pytest.approx(
        20.0
    )


def test_turn_definition_states_the_pipeline_constants():
    text = m.turn_definition()
    for part in ("1 cm", "0.15 m", "30 degrees", "0.5 m"):
        assert part in text
