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
    u, w = tr.pursue((5.0, 5.0, 0.0), (6.0, 6.0), None)
    assert w / u == pytest.approx(2 * math.sin(math.pi / 4) / math.sqrt(2))  # κ = 2 sin α / L
    u, w = tr.pursue((5.0, 5.0, 0.0), (4.0, 5.0), None)  # target behind: turn in place
    assert u == 0.0 and abs(w) > 0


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
    assert np.isinf(PurePursuitTracker().time_to_collision((0, 0, 0), 1.0, 0.0, np.zeros((0, 2))))
