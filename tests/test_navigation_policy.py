from __future__ import annotations

import numpy as np
import pytest
from test_dwa import make_context

import acodwa_env
from acodwa_env.errors import ConfigError, PlanningError
from acodwa_env.kinematics import decode_action
from acodwa_env.policy import Policy, RandomPolicy
from baselines.navigation_policy import convergence_iteration, speed_cap
from baselines.registry import available_policies, make_policy, resolve

POLICIES = ["aco_dwa", "aco_dwa_fixed", "astar_dwa", "aco", "ga", "dwa", "random"]
ARRIVING = {"aco_dwa", "aco_dwa_fixed", "astar_dwa", "aco", "ga"}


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


def test_deterministic_for_a_seed():
    ctx = _corridor_context()
    runs = []
    for _ in range(2):
        p = make_policy("aco", **{"global_planner.params.n_iterations": 30})
        p.reset(ctx, seed=7)
        runs.append(p.stats()["global_plan"]["cells"])
    assert runs[0] == runs[1]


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
        pols[a].reset(infos[a]["context"], seed=seed)
    arrived, collisions = set(), 0
    while env.agents:
        obs, _, _, _, infos = env.step({a: pols[a].act(obs[a]) for a in env.agents})
        for a, info in infos.items():
            collisions += sum(info["collisions"].values())
            if info["reached_goal"]:
                arrived.add(a)
    return arrived, collisions


@pytest.mark.skipif(not hasattr(acodwa_env, "parallel_env"), reason="environment not available")
def test_fast_integration_astar_dwa_corner_to_corner():
    arrived, collisions = _drive("astar_dwa", 1, 900)
    assert arrived == {"robot_0"}
    assert collisions == 0


@pytest.mark.slow
@pytest.mark.parametrize("name", POLICIES)
def test_one_robot_corner_to_corner(name):
    arrived, collisions = _drive(name, 1, 1200)
    print(f"{name}: arrived={sorted(arrived)} collisions={collisions}")
    if name in ARRIVING:
        assert arrived == {"robot_0"}, f"{name} did not arrive"


@pytest.mark.slow
@pytest.mark.parametrize("name", POLICIES)
def test_four_robots_crossing(name):
    arrived, collisions = _drive(name, 4, 1500)
    print(f"{name}: arrived={sorted(arrived)} collisions={collisions}")
    if name in ARRIVING:
        assert len(arrived) >= 3, f"{name}: only {sorted(arrived)} arrived"
