from __future__ import annotations

import math

import numpy as np
import pytest
from test_dwa import make_context, open_context

import acodwa_env
from acodwa_env.errors import ConfigError, PlanningError
from acodwa_env.kinematics import decode_action
from acodwa_env.metrics import convergence_iteration
from acodwa_env.policy import Policy, RandomPolicy
from acodwa_env.sim.contacts import KINDS
from baselines.local_controllers.obstacles import (
    ObstacleSource,
    ObstacleTracker,
    camera_points,
    virtual_ranges,
)
from baselines.local_controllers.scan import static_distance_field, synthetic_scan
from baselines.local_controllers.static_gap import gap_heuristic_weight, static_gap_danger
from baselines.local_controllers.traffic import TrafficRules
from baselines.navigation_policy import speed_cap
from baselines.registry import available_policies, make_policy, resolve

POLICIES = ["aco_dwa", "aco_dwa_fixed", "aco_dwa_camera", "astar_dwa", "aco", "ga", "dwa", "random"]
# closed-loop tests run without the camera (aco_dwa_camera needs perception.enabled)
CLOSED_LOOP = [p for p in POLICIES if p != "aco_dwa_camera"]
ARRIVING = {"aco_dwa", "aco_dwa_fixed", "astar_dwa", "aco", "ga"}
# in the crossing only the DWA stacks with a global path are designed to resolve encounters: the
# tracker baselines (aco, ga) stop and replan, and two of them facing each other in an aisle can
# wait for ever (aco: 24 of 32 robot-runs arrive over seeds 0-7, ga 28; docs/planners_local.md)
RESOLVING = {"aco_dwa", "aco_dwa_fixed", "astar_dwa"}


def test_every_config_builds_a_policy():
    assert set(POLICIES) <= set(available_policies())
    for name in POLICIES:
        p = make_policy(name)
        assert isinstance(p, Policy)
    assert isinstance(make_policy("random"), RandomPolicy)
    assert isinstance(make_policy("acodwa_env.policy:RandomPolicy"), RandomPolicy)


def test_registry_rejects_unknown_keys_and_names():
    with pytest.raises(ConfigError, match="bogus"):
        make_policy("aco_dwa", **{"local_controller.params.bogus": 1})
    with pytest.raises(ConfigError, match="typo_section"):
        make_policy("aco_dwa", typo_section=1)
    with pytest.raises(ConfigError, match="n_antz"):
        make_policy("aco", **{"global_planner.params.n_antz": 3})
    with pytest.raises(ConfigError, match="unknown policy"):
        make_policy("no_such_policy")
    with pytest.raises(ConfigError):
        resolve("not-an-entry-point")
    p = make_policy("aco_dwa", **{"weights.params.k_th": 5, "local_controller.params.n_w": 11})
    assert p.local.weight_adapter.k_th == 5 and p.local.n_w == 11


def test_convergence_iteration_and_speed_cap():
    assert convergence_iteration(np.array([np.inf, 9.0, 7.0, 7.0])) == 3
    lim = acodwa_env.config.RobotConfig().limits
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]])
    cap = speed_cap(np.zeros(2), np.array([30.0, 0.0]), path, lim, 0.3)
    assert cap == pytest.approx(np.sqrt(0.8**2 + 2 * 1.0))  # 90° turn 1 m ahead
    assert speed_cap(np.zeros(2), np.array([0.1, 0.0]), None, lim, 0.3) == 0.0


def test_speed_cap_reads_a_corner_split_over_grid_vertices_as_one_turn():
    # a grid path turns 90° as two 45° vertices one diagonal step apart: the corner speed is
    # the 90° one (0.8 m/s), not twice it, once the turns within corner_span are added up
    lim = acodwa_env.config.RobotConfig().limits
    goal = np.array([30.0, 0.0])
    split = np.array([[0.0, 0.0], [0.2, 0.0], [0.7, 0.5], [0.7, 3.0]])
    one_turn = np.sqrt(0.8**2 + 2 * 1.0 * 0.2)
    assert speed_cap(np.zeros(2), goal, split, lim, 0.3, corner_span=1.5) == pytest.approx(one_turn)
    per_vertex = speed_cap(np.zeros(2), goal, split, lim, 0.3)
    assert per_vertex == pytest.approx(np.sqrt(1.6**2 + 2 * 1.0 * 0.2))
    # a jog to the next lane turns twice as well; a repeated point (the robot's projection on
    # a vertex) is no turn; vertices farther apart than the span stay apart
    jog = np.array([[0.0, 0.0], [0.0, 0.0], [0.2, 0.0], [0.7, 0.5], [1.2, 0.5], [5.0, 0.5]])
    assert speed_cap(np.zeros(2), goal, jog, lim, 0.3, corner_span=1.5) == pytest.approx(one_turn)
    apart = np.array([[0.0, 0.0], [0.2, 0.0], [2.2, 2.0], [2.2, 6.0]])
    assert speed_cap(np.zeros(2), goal, apart, lim, 0.3, corner_span=1.5) == pytest.approx(
        np.sqrt(1.6**2 + 2 * 1.0 * 0.2)
    )
    straight = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [6.0, 0.0]])
    assert speed_cap(np.zeros(2), goal, straight, lim, 0.3, corner_span=1.5) == lim.v_max


def _corridor_context():
    occ = np.zeros((5, 12), dtype=bool)
    occ[2, 2:10] = True  # a wall splitting a 12 x 5 map into two corridors
    return make_context(occ, start=(0.5, 0.5, 0.0), goal=(11.5, 0.5))


def test_reset_plans_and_unreachable_goal_raises():
    ctx = _corridor_context()
    p = make_policy("astar_dwa")
    p.reset(ctx, seed=0)
    assert p.stats()["global_plan"]["length"] > 10
    assert np.allclose(p.path[-1], ctx.goal)
    occ = np.zeros((5, 12), dtype=bool)
    occ[:, 6] = True  # wall across the map
    blocked = make_context(occ, start=(0.5, 0.5, 0.0), goal=(11.5, 0.5))
    with pytest.raises(PlanningError, match="no global path"):
        make_policy("astar_dwa").reset(blocked, seed=0)
    fallback = make_policy("astar_dwa", **{"navigation.on_unreachable": "straight"})
    fallback.reset(blocked, seed=0)
    assert fallback.path.shape == (2, 2)


def _observation(pose, goal_world, lidar):
    c, s = np.cos(pose[2]), np.sin(pose[2])
    d = np.asarray(goal_world) - pose[:2]
    goal = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]], dtype=np.float32)
    return {
        "pose": pose.astype(np.float32),
        "goal": goal,
        "velocity": np.zeros(2, np.float32),
        "lidar": lidar.astype(np.float32),
    }


def test_act_replans_on_new_goal_and_reports_overlay():
    ctx = _corridor_context()
    p = make_policy("aco_dwa", **{"global_planner.params.n_iterations": 50})
    p.reset(ctx, seed=1)
    lidar = np.full(ctx.ray_angles.size, ctx.lidar.range)
    pose = np.array([0.5, 0.5, 0.0])
    a = p.act(_observation(pose, ctx.goal, lidar))
    assert a.shape == (2,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
    v, _ = decode_action(a, ctx.robot.limits)
    assert 0.0 <= v <= 0.2
    assert len(p.stats()["plans"]) == 1
    p.act(_observation(pose, (11.5, 4.5), lidar))  # handling mode: a new goal arrives
    st = p.stats()
    assert len(st["plans"]) == 2 and st["plans"][1]["reason"] == "new_goal"
    assert len(st["local_times_ms"]) == 2 and st["global_plan"]["iterations"] == 50
    ov = p.overlay()
    assert len(ov["polylines"]) == 2 and all(pl[0].shape[1] == 2 for pl in ov["polylines"])


def test_replan_iterations_first_plan_full_budget_later_plans_reduced():
    ctx = _corridor_context()
    lidar = np.full(ctx.ray_angles.size, ctx.lidar.range)
    pose = np.array([0.5, 0.5, 0.0])
    for name, key in (("aco_dwa", "n_iterations"), ("ga", "n_generations")):
        p = make_policy(name, **{f"global_planner.params.{key}": 60,
                                 "navigation.replan_iterations": 20})  # fmt: skip
        assert p.replan_iterations == 20
        p.reset(ctx, seed=3)
        p.act(_observation(pose, (11.5, 4.5), lidar))  # new task
        p._plan(pose[:2], reason="replan")  # a blocked replan
        plans = p.stats()["plans"]
        assert [pl["iterations"] for pl in plans] == [60, 20, 20]
        assert [pl["reason"] for pl in plans] == ["reset", "new_goal", "replan"]
        assert p.global_planner.params[key] == 60  # the full budget is restored
        p.reset(ctx, seed=3)  # a new episode plans with the full budget again
        assert p.stats()["plans"][0]["iterations"] == 60
    full = make_policy("aco_dwa", **{"global_planner.params.n_iterations": 30,
                                     "navigation.replan_iterations": None})  # fmt: skip
    full.reset(ctx, seed=3)
    full.act(_observation(pose, (11.5, 4.5), lidar))
    assert [pl["iterations"] for pl in full.stats()["plans"]] == [30, 30]
    for name in ("aco", "aco_dwa", "aco_dwa_fixed", "aco_dwa_camera", "ga"):
        assert make_policy(name).replan_iterations == 200
    with pytest.raises(ConfigError, match="iteration budget"):
        make_policy("astar_dwa", **{"navigation.replan_iterations": 50})
    with pytest.raises(ConfigError, match="replan_iterations"):
        make_policy("aco", **{"navigation.replan_iterations": 0})


def test_deterministic_for_a_seed():
    ctx = _corridor_context()
    runs = []
    for _ in range(2):
        p = make_policy("aco", **{"global_planner.params.n_iterations": 30})
        p.reset(ctx, seed=7)
        runs.append(p.stats()["global_plan"]["cells"])
    assert runs[0] == runs[1]


def _detections(rows):
    det = np.zeros((8, 6), np.float32)
    for i, (rng, bearing, cls) in enumerate(rows):
        det[i, :2] = rng, bearing
        det[i, 2 + ("robot", "worker", "cart").index(cls)] = 1.0
        det[i, 5] = 1.0
    return det


def _obs(ctx, pose, lidar=None, det=None):
    o = {"pose": np.asarray(pose, np.float32)}
    o["lidar"] = (
        np.full(ctx.ray_angles.size, ctx.lidar.range, np.float32) if lidar is None else lidar
    )
    if det is not None:
        o["detections"] = det
    return o


def test_camera_points_have_class_sizes():
    pose = np.array([5.0, 5.0, 0.0])
    pts = camera_points(_detections([(2.0, 0.0, "robot")]), pose)
    assert pts[:, 0].min() == pytest.approx(6.65) and pts[:, 0].max() == pytest.approx(7.35)
    assert np.ptp(pts[:, 1]) == pytest.approx(0.5)
    w = camera_points(_detections([(2.0, math.pi / 2, "worker")]), pose)
    assert np.hypot(w[:, 0] - 5.0, w[:, 1] - 7.0) == pytest.approx(0.25)
    cart = camera_points(_detections([(3.0, 0.0, "cart")]), pose)
    assert np.ptp(cart[:, 0]) == pytest.approx(1.0) and np.ptp(cart[:, 1]) == pytest.approx(0.6)
    assert camera_points(np.zeros((8, 6), np.float32), pose).shape == (0, 2)


def test_virtual_ranges_match_the_reference_ray_caster():
    occ = np.zeros((10, 20), dtype=bool)
    occ[4:6, 8:10] = True
    ctx = make_context(occ, start=(2.0, 5.0, 0.0))
    field = static_distance_field(ctx.layout.grid)
    pose = np.array([2.0, 5.0, 0.3])
    ref = synthetic_scan(ctx.layout.grid, pose, ctx.ray_angles, 8.0)
    got = virtual_ranges(field, pose, ctx.ray_angles, 8.0)
    assert np.abs(got - ref).max() < 0.1


def test_obstacle_source_modes():
    ctx = open_context()
    field = static_distance_field(ctx.layout.grid)
    pose = np.array([2.0, 5.0, 0.0])
    lidar = synthetic_scan(ctx.layout.grid, pose, ctx.ray_angles, 5.0, [(4.0, 5.0, 0.3)])
    det = _detections([(3.0, math.pi / 2, "worker")])
    obs = _obs(ctx, pose, lidar.astype(np.float32), det)
    args = (pose, ctx.ray_angles, 5.0, field, 0.0)
    lid = ObstacleSource("lidar").scan(obs, *args)
    cam = ObstacleSource("camera").scan(obs, *args)
    fus = ObstacleSource("fused").scan(obs, *args)
    near_robot = lambda s: (np.hypot(*(s.dynamic_points - [4.0, 5.0]).T) < 0.5).sum()  # noqa: E731
    near_worker = lambda s: (np.hypot(*(s.dynamic_points - [2.0, 8.0]).T) < 0.5).sum()  # noqa: E731
    assert near_robot(lid) > 0 and near_worker(lid) == 0  # lidar: only what the lidar hits
    assert near_robot(cam) == 0 and near_worker(cam) > 0  # camera: only detections
    assert near_robot(fus) > 0 and near_worker(fus) > 0  # fused: both
    # the camera mode's static obstacles come from the floor plan (the map edge here)
    assert cam.static.any() and cam.dynamic_velocities.shape == cam.dynamic_points.shape
    with pytest.raises(ConfigError, match="perception"):
        ObstacleSource("camera").scan(_obs(ctx, pose), *args)
    with pytest.raises(ConfigError):
        ObstacleSource("radar")


def test_tracker_estimates_velocity_of_a_moving_cluster():
    tr = ObstacleTracker()
    blob = np.array([[0.0, 0.0], [0.1, 0.05], [0.0, 0.1]])
    parked = np.array([[5.0, 5.0], [5.1, 5.0]])
    for k in range(8):
        t = 0.1 * k
        shift = np.array([1.2 * t, -0.5 * t])
        pts = np.concatenate([blob + shift, parked])
        vel = tr.update(pts, t)
    assert vel[:3] == pytest.approx(np.tile([1.2, -0.5], (3, 1)), abs=1e-6)
    assert vel[3:] == pytest.approx(np.zeros((2, 2)))  # standing still
    assert len(tr.tracks) == 2
    assert tr.update(np.zeros((0, 2)), 2.0).shape == (0, 2) and not tr.tracks  # aged out


def test_traffic_keeps_right_and_one_of_two_head_on_robots_yields():
    occ = np.zeros((6, 20), dtype=bool)
    occ[0:2, :] = True  # a 2 m aisle, y in [2, 4]
    occ[4:6, :] = True
    ctx = make_context(occ, start=(2.0, 3.5, 0.0))
    field = static_distance_field(ctx.layout.grid)
    rules = TrafficRules()
    east = np.array([5.0, 3.5, 0.0])
    other = np.array([[7.5, 3.5]])
    tgt, cap = rules.apply(east, 1.5, np.array([6.5, 3.5]), other, np.array([[-1.5, 0.0]]), field)
    assert tgt[1] < 3.0 and tgt[1] >= 2.4 and cap == pytest.approx(rules.yield_speed)  # heading 0
    west = np.array([7.5, 3.5, math.pi])
    tgt2, cap2 = rules.apply(
        west, 1.5, np.array([6.0, 3.5]), east[None, :2], np.array([[1.5, 0]]), field
    )
    assert tgt2[1] > 3.4 and cap2 is None  # keeps right (north when driving west), does not yield
    free, none = rules.apply(east, 1.5, np.array([6.5, 3.5]), np.zeros((0, 2)), None, field)
    assert free == pytest.approx([6.5, 3.5]) and none is None


def test_static_gap_heuristic():
    occ = np.zeros((20, 20), dtype=bool)
    occ[9:11, 4:16] = True
    ctx = make_context(occ)
    z = static_gap_danger(ctx.layout.grid)
    assert z.max() == pytest.approx(1.0) and z.min() >= 0.0 and np.all(z[occ] == 0)
    assert z[8, 10] > 0.3 and z[15, 10] == 0.0  # beside the shelf vs 5 m from everything
    hw = gap_heuristic_weight(ctx.layout.grid, kappa=0.5)
    assert hw.min() == pytest.approx(0.5) and hw.max() <= 1.0


def _drive(name, n_robots, max_cycles, seed=0, **overrides):
    if n_robots == 1:
        tasks = {"starts": [(0.5, 0.5, 0.0)], "goals": [(29.5, 29.5)]}
    else:
        tasks = {
            "starts": [(0.5, 0.5, 0.0), (29.5, 29.5, 3.14), (0.5, 29.5, 0.0), (29.5, 0.5, 3.14)],
            "goals": [(29.5, 29.5), (0.5, 0.5), (29.5, 0.5), (0.5, 29.5)],
        }
    env = acodwa_env.parallel_env(n_robots=n_robots, max_cycles=max_cycles, tasks=tasks)
    obs, infos = env.reset(seed=seed)
    pols = {}
    for a in env.agents:
        pols[a] = make_policy(name, **overrides)
        pols[a].reset(env.episode_context(a), seed=seed)
    arrived, collisions = set(), 0
    while env.agents:
        obs, _, _, _, infos = env.step({a: pols[a].act(obs[a]) for a in env.agents})
        for a, info in infos.items():
            collisions += sum(info[f"collisions_{k}"] for k in KINDS)
            if info["reached_goal"]:
                arrived.add(a)
    return arrived, collisions


@pytest.mark.skipif(not hasattr(acodwa_env, "parallel_env"), reason="environment not available")
def test_fast_integration_astar_dwa_corner_to_corner():
    arrived, collisions = _drive("astar_dwa", 1, 900)
    assert arrived == {"robot_0"}
    assert collisions == 0


@pytest.mark.slow
@pytest.mark.parametrize("name", CLOSED_LOOP)
def test_one_robot_corner_to_corner(name):
    arrived, collisions = _drive(name, 1, 1200)
    print(f"{name}: arrived={sorted(arrived)} collisions={collisions}")
    if name in ARRIVING:
        assert arrived == {"robot_0"}, f"{name} did not arrive"


@pytest.mark.slow
@pytest.mark.parametrize("name", CLOSED_LOOP)
def test_four_robots_crossing(name):
    arrived, collisions = _drive(name, 4, 1500)
    print(f"{name}: arrived={sorted(arrived)} collisions={collisions}")
    if name in RESOLVING:
        assert len(arrived) >= 3, f"{name}: only {sorted(arrived)} arrived"


def test_eq10_node_adjustment_moves_an_aisle_path_to_the_middle():
    """A 2 m aisle of 1 m cells: the path runs along one cell column, 0.5 m from a shelf face;
    eq (10) (``navigation.adjust_threshold``) shifts its interior nodes to the aisle's middle."""
    occ = np.zeros((12, 6), dtype=bool)
    occ[:, :2] = True
    occ[:, 4:] = True  # shelves on both sides of the aisle x in [2, 4]
    occ[0, :] = occ[-1, :] = False
    ctx = make_context(occ, start=(2.5, 0.5, math.pi / 2), goal=(2.5, 11.5))
    plain = make_policy("astar_dwa", **{"navigation.adjust_threshold": None})
    plain.reset(ctx, seed=0)
    adjusted = make_policy("astar_dwa", **{"navigation.adjust_threshold": 1.0})
    adjusted.reset(ctx, seed=0)
    inside = (plain.path[:, 1] > 2.0) & (plain.path[:, 1] < 10.0)
    assert np.allclose(plain.path[inside, 0] % 1.0, 0.5)  # cell centres, off the middle
    mid = (adjusted.path[:, 1] > 2.0) & (adjusted.path[:, 1] < 10.0)
    assert mid.sum() >= 5
    assert np.abs(adjusted.path[mid, 0] - 3.0).max() <= 0.1
    assert adjusted.path[0] == pytest.approx(plain.path[0])  # start and goal stay
    assert adjusted.path[-1] == pytest.approx(plain.path[-1])
    with pytest.raises(ConfigError, match="adjust_threshold"):
        make_policy("astar_dwa", **{"navigation.adjust_threshold": -1.0})
