from __future__ import annotations

import math

import numpy as np
import pytest
from test_dwa import open_context, scan_for

from acodwa_env.errors import ConfigError
from acodwa_env.kinematics import unicycle_step
from baselines.local_controllers.tracker import PurePursuitTracker


def test_pure_pursuit_geometry():
    ctx = open_context()
    tr = PurePursuitTracker(v_max=1.0, k_curvature=0.0)
    tr.reset(ctx)
    u, w = tr.pursue((5.0, 5.0, 0.0), (6.0, 5.0), None)
    assert u == pytest.approx(1.0) and w == pytest.approx(0.0)
    u, w = tr.pursue((5.0, 5.0, 0.0), (6.0, 5.5), None)
    alpha = math.atan2(0.5, 1.0)  # 26.6°, under the 30° turn-in-place threshold
    assert w / u == pytest.approx(2 * math.sin(alpha) / math.hypot(1.0, 0.5))  # κ = 2 sin α / L
    u, w = tr.pursue((5.0, 5.0, 0.0), (4.0, 5.0), None)  # target behind: turn in place
    assert u == 0.0 and abs(w) > 0


def test_a_turn_in_place_goes_on_to_the_exit_angle():
    # 40° off: turn in place; the turn goes on at 20° (above the 15° exit), where a robot that
    # was not turning drives; at 10° it drives again
    ctx = open_context()
    tr = PurePursuitTracker()
    tr.reset(ctx)
    target = (6.0, 5.0)

    def off(deg):
        return (5.0, 5.0, -math.radians(deg))

    assert tr.pursue(off(40), target, None)[0] == 0.0 and tr.turning
    u, w = tr.pursue(off(20), target, None)
    assert u == 0.0 and w > 0 and tr.turning
    u, _ = tr.pursue(off(10), target, None)
    assert u > 0 and not tr.turning
    assert tr.pursue(off(20), target, None)[0] > 0  # not turning: 20° is under the threshold
    tr.pursue(off(40), target, None)
    tr.reset(ctx)  # a new episode starts out of the turn
    assert not tr.turning and tr.pursue(off(20), target, None)[0] > 0
    # rotate_exit = rotate_threshold is the rule without hysteresis
    plain = PurePursuitTracker(rotate_threshold=math.pi / 3, rotate_exit=math.pi / 3)
    plain.reset(ctx)
    assert plain.pursue(off(70), target, None)[0] == 0.0
    assert plain.pursue(off(50), target, None)[0] > 0


def test_slows_for_the_goal():
    ctx = open_context()
    tr = PurePursuitTracker(v_max=2.0)
    tr.reset(ctx)
    u, _ = tr.pursue((5.0, 5.0, 0.0), (5.5, 5.0), (5.5, 5.0))
    assert u <= math.sqrt(2 * 1.0 * (0.5 - 0.15)) + 1e-9


def test_stops_when_time_to_collision_below_one_second():
    ctx = open_context()
    tr = PurePursuitTracker(v_max=1.5)
    tr.reset(ctx)
    pose = (5.0, 5.0, 0.0)
    d = tr.compute(pose, (1.0, 0.0), (10.0, 5.0), scan_for(ctx, pose, [(6.5, 5.0, 0.3)]))
    assert tr.blocked and d.v == 0.0 and d.recovery == "stop"
    d = tr.compute(pose, (1.0, 0.0), (10.0, 5.0), scan_for(ctx, pose, [(9.0, 5.0, 0.3)]))
    assert not tr.blocked and d.v > 0.5


def test_follows_a_straight_line_closed_loop():
    ctx = open_context()
    tr = PurePursuitTracker()
    tr.reset(ctx)
    x, y, th, v = 3.0, 4.6, 0.3, 0.0
    for _ in range(80):
        target = (x + 1.0, 5.0)
        d = tr.compute((x, y, th), (v, 0.0), target, scan_for(ctx, (x, y, th)))
        v = d.v
        x, y, th = (float(a) for a in unicycle_step(x, y, th, d.v, d.w, 0.1))
    assert abs(y - 5.0) < 0.05 and x > 9.0


def test_bad_parameters():
    with pytest.raises(ConfigError):
        PurePursuitTracker(v_max=0.0)
    with pytest.raises(ConfigError, match="rotate_exit"):
        PurePursuitTracker(rotate_threshold=0.3, rotate_exit=0.5)
    assert np.isinf(PurePursuitTracker().time_to_collision((0, 0, 0), 1.0, 0.0, np.zeros((0, 2))))


def _drive(tr, ctx, pose, target, goal, steps):
    """Closed loop on the unicycle model with synthetic scans; returns the poses and decisions."""
    x, y, th = pose
    v = 0.0
    poses, decisions = [], []
    for _ in range(steps):
        d = tr.compute((x, y, th), (v, 0.0), target, scan_for(ctx, (x, y, th)), goal=goal)
        v = d.v
        x, y, th = (float(a) for a in unicycle_step(x, y, th, d.v, d.w, 0.1))
        poses.append((x, y, th))
        decisions.append(d)
    return np.array(poses), decisions


def test_stop_check_ends_at_a_goal_that_sits_against_a_wall():
    # goal in the cell beside the east wall (x = 20), the robot 0.35 m short of it, standing:
    # the wall is inside the 1 s check, but the robot stops at the goal before it
    ctx = open_context()
    tr = PurePursuitTracker()
    tr.reset(ctx)
    goal = (19.5, 5.0)
    pose = (19.15, 5.0, 0.0)
    cap = math.sqrt(2 * 1.0 * (0.35 - 0.15))
    d = tr.compute(pose, (0.0, 0.0), goal, scan_for(ctx, pose), goal=None, speed_cap=cap)
    assert tr.blocked and d.v == 0.0  # without the goal the wall stops it (the old stall)
    d = tr.compute(pose, (0.0, 0.0), goal, scan_for(ctx, pose), goal=goal, speed_cap=cap)
    assert not tr.blocked and d.v > 0.3
    # closed loop from 3.5 m away: it arrives within the 0.3 m tolerance, never blocked
    tr.reset(ctx)
    poses, decisions = _drive(tr, ctx, (16.0, 5.0, 0.0), goal, goal, 80)
    assert np.hypot(*(poses[-1, :2] - goal)) <= 0.3
    assert not any(d.recovery for d in decisions)
    assert poses[:, 0].max() < 20.0 - 0.35  # the front never reached the wall


def test_stop_check_still_stops_for_an_obstacle_at_the_goal():
    ctx = open_context()
    tr = PurePursuitTracker()
    tr.reset(ctx)
    pose, goal = (14.0, 5.0, 0.0), (15.0, 5.0)
    scan = scan_for(ctx, pose, [(15.3, 5.0, 0.3)])  # something stands on the goal
    d = tr.compute(pose, (0.5, 0.0), goal, scan, goal=goal, speed_cap=1.0)
    assert tr.blocked and d.v == 0.0


def test_backs_off_after_being_blocked_and_re_approaches():
    ctx = open_context()
    tr = PurePursuitTracker(recovery_after=2.0, backoff_distance=0.5)
    tr.reset(ctx)
    # facing the east wall 0.6 m ahead with the target behind it: blocked for ever without help
    start = (19.0, 5.0, 0.0)
    poses, decisions = _drive(tr, ctx, start, (21.0, 5.0), None, 100)
    kinds = [d.recovery for d in decisions]
    first = kinds.index("backoff")
    assert set(kinds[:first]) == {"stop"} and first == pytest.approx(20, abs=1)  # 2 s blocked
    end = kinds.index(None, first)  # the first back-off's last step
    turned = [i for i in range(first, end) if decisions[i].w]
    assert turned and abs(math.remainder(poses[turned[-1], 2] - math.pi, 2 * math.pi)) < 0.4
    assert poses[:, 0].min() <= start[0] - 0.45  # drove ~0.5 m away from the wall
    assert None in kinds[first:]  # then it tracked again (re-approach)
    with pytest.raises(ConfigError):
        PurePursuitTracker(recovery_after=0.0)
    tr = PurePursuitTracker(recovery_after=None)
    tr.reset(ctx)
    _, decisions = _drive(tr, ctx, start, (21.0, 5.0), None, 60)
    assert {d.recovery for d in decisions} == {"stop"}
