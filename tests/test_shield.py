"""The command shield (eq 15 and the dynamic TTC on another controller's command) and the
learner's stall handover (docs/rl.md, "Shield and handover")."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import acodwa_env
from acodwa_env.errors import ConfigError
from agents.residual import StallHandover, make_shield
from baselines.local_controllers.scan import process_scan
from baselines.local_controllers.shield import CommandShield

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(autouse=True)
def _cwd(monkeypatch):
    monkeypatch.chdir(ROOT)


def _shield_at(pose: tuple[float, float, float], hits: dict[float, float] | None = None):
    """A reset shield of the paper site and a scan from ``pose`` (angle -> range of a hit)."""
    env = acodwa_env.parallel_env("configs/env/paper_single.yaml")
    env.reset(seed=0)
    ctx = env.episode_context("robot_0")
    shield = make_shield("aco_dwa")
    shield.reset(ctx)
    ranges = np.full(ctx.ray_angles.size, ctx.lidar.range)
    for angle, r in (hits or {}).items():
        ranges[int(np.argmin(np.abs(ctx.ray_angles - angle)))] = r
    scan = process_scan(ranges, ctx.ray_angles, pose, ctx.lidar.range, shield.controller.field)
    return shield, scan, ctx


def test_a_free_command_passes_unchanged():
    shield, scan, ctx = _shield_at((0.5, 0.5, 0.0))  # the corner start, facing along the wall
    assert ctx.start[:2] == pytest.approx((0.5, 0.5), abs=0.3)
    assert shield.filter((0.5, 0.5, 0.0), 0.3, 0.2, scan) == (0.3, 0.2)
    assert shield.stats.decisions == 1 and shield.stats.slowed == shield.stats.stopped == 0


def test_a_command_into_the_wall_is_slowed_to_one_that_stops_in_time():
    pose = (0.5, 0.5, math.pi)  # facing the west wall, its front 0.15 m from it
    shield, scan, _ = _shield_at(pose)
    v, w = shield.filter(pose, 1.5, 0.0, scan)
    assert v < 1.5 and w == 0.0
    assert shield.controller.safe(pose, np.array([v]), np.array([w]), scan)[0]
    assert not shield.controller.safe(pose, np.array([1.5]), np.array([0.0]), scan)[0]


def test_an_obstacle_ahead_on_the_lidar_stops_the_robot():
    pose = (0.5, 0.5, 0.0)
    shield, scan, _ = _shield_at(pose, {0.0: 0.35 + 0.3})  # a point 0.3 m ahead of the front
    assert len(scan.dynamic_points) == 1
    assert shield.filter(pose, 1.0, 0.0, scan) == (0.0, 0.0)
    assert shield.stats.stopped == 1


@pytest.mark.parametrize(
    "fractions", [(), (1.0, 0.5), (1.0, 1.0, 0.0), (1.5, 0.0), (0.5, 0.7, 0.0)]
)
def test_shield_fractions_must_descend_to_zero(fractions):
    shield, _, _ = _shield_at((0.5, 0.5, 0.0))
    with pytest.raises(ConfigError, match="descend"):
        CommandShield(shield.controller, fractions)


def test_shield_needs_a_dwa_planner():
    with pytest.raises(ConfigError, match="no dwa local controller"):
        make_shield("aco")


def test_handover_after_standing_for_hold_seconds_then_for_drive_seconds():
    h = StallHandover(hold=0.5, drive=0.3)
    h.reset(0.1)
    # standing while the base would drive: steps 1-4 hold, the 5th (0.5 s) hands over
    assert [h.to_base(0.0, 1.0, 0.0) for _ in range(5)] == [False] * 4 + [True]
    # the base then drives for 0.3 s in all (this step and two more), whatever the robot does
    assert [h.to_base(0.5, 1.0, 0.5) for _ in range(3)] == [True, True, False]
    assert h.count == 1


def test_no_handover_while_the_base_itself_stops_or_the_robot_moves():
    h = StallHandover(hold=0.3, drive=0.2)
    h.reset(0.1)
    assert not any(h.to_base(0.0, 0.0, 0.0) for _ in range(10))  # the tracker waits too
    assert not any(h.to_base(0.3, 1.0, 0.0) for _ in range(10))  # the robot is moving
    assert not any(h.to_base(0.0, 1.0, 0.4) for _ in range(10))  # it is commanded to move
    assert h.count == 0


@pytest.mark.parametrize("kw", [{"hold": 0}, {"drive": -1}, {"still_speed": -0.1}])
def test_handover_bad_settings_are_config_errors(kw):
    with pytest.raises(ConfigError, match="stall handover"):
        StallHandover(**kw)


def test_the_shipped_aco_ppo_has_the_shield_and_handover_and_reaches_the_corner_goal():
    """The paper's corner task (tuning seed 0): without the handover the correction stood 2 cm
    outside the arrival radius, 0.5 m from two walls, to the end."""
    from baselines.evaluation.experiment import load_experiment, scenario_configs
    from baselines.registry import make_policy

    pol = make_policy("aco_ppo")
    assert pol.shield is not None and pol.handover is not None
    exp, path = load_experiment(ROOT / "configs/experiments/paper.yaml")
    cfg = scenario_configs(exp, path)["corner"]
    env = acodwa_env.parallel_env(cfg)
    obs, _ = env.reset(seed=0)
    pol.reset(env.episode_context("robot_0"), seed=0)
    done = False
    for _ in range(cfg.max_cycles):
        obs, _, term, trunc, infos = env.step({"robot_0": pol.act(obs["robot_0"])})
        if term["robot_0"] or trunc["robot_0"]:
            done = bool(infos["robot_0"].get("success", term["robot_0"]))
            break
    assert done, "the corner goal was not reached"
    assert pol.stats()["handovers"] >= 1


def test_shield_and_base_need_the_right_local_controller():
    """A shield on a tracker config, or a residual base on a DWA config, is a clear error."""
    from agents.residual import TrackerBase

    with pytest.raises(ConfigError, match=r"shield planner 'aco' has no dwa local controller"):
        make_shield("aco")
    with pytest.raises(ConfigError, match=r"base planner 'aco_dwa' has no tracker local"):
        TrackerBase("aco_dwa")
