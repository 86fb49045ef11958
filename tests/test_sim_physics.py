"""Physics: closed-form arcs, wall contact, collision counting, lidar against brute force."""

import math
import pickle

import numpy as np
import pytest

import acodwa_env
from acodwa_env.kinematics import encode_action, unicycle_step
from acodwa_env.sim.lidar import raycast, raycast_reference


def _open_env(**kw):
    return acodwa_env.parallel_env(
        layout="open_10x10", n_robots=1, max_cycles=400,
        tasks={"starts": [(2.0, 2.0, 0.0)], "goals": [(9.5, 9.5)], "goal_tolerance": 0.05},
        **kw,
    )  # fmt: skip


def test_commanded_arc_follows_closed_form():
    """At a steady command the robot traces the exact unicycle arc.

    pymunk integrates positions before it solves joints, so each new chord velocity reaches the
    body one substep (25 ms) late: over 2.5 m of arc that costs about 3 cm (1.2 %), documented
    in docs/environment.md. The first 2 s bring the robot to the steady (v, w).
    """
    env = _open_env()
    env.reset(seed=0)
    act = encode_action(1.0, 0.5, env.config.robot.limits)
    for _ in range(20):
        _, _, _, _, info = env.step({"robot_0": act})
    np.testing.assert_allclose(info["robot_0"]["velocity"], [1.0, 0.5], atol=1e-6)
    x, y, th = info["robot_0"]["pose"]
    for _ in range(25):
        _, _, _, _, info = env.step({"robot_0": act})
    ex, ey, eth = unicycle_step(x, y, th, 1.0, 0.5, 2.5)
    pose = info["robot_0"]["pose"]
    assert math.hypot(pose[0] - ex, pose[1] - ey) < 0.015 * 2.5
    assert abs(math.remainder(pose[2] - eth, 2 * math.pi)) < 0.02


def test_velocity_ramp_respects_acceleration_limits():
    env = _open_env()
    env.reset(seed=0)
    act = np.array([1.0, 1.0], np.float32)
    prev = np.zeros(2)
    for _ in range(15):
        _, _, _, _, info = env.step({"robot_0": act})
        vel = info["robot_0"]["velocity"]
        assert vel[0] - prev[0] <= 1.0 * 0.1 + 1e-6
        assert vel[1] - prev[1] <= 3.0 * 0.1 + 1e-6
        prev = vel
    assert prev[0] == pytest.approx(1.5, abs=1e-6)
    assert prev[1] == pytest.approx(2.5, abs=1e-6)


def test_drive_into_wall_one_event_and_stops():
    env = acodwa_env.parallel_env(
        layout="open_10x10", n_robots=1, max_cycles=200,
        tasks={"starts": [(5.0, 5.0, 0.0)], "goals": [(0.5, 0.5)]},
    )  # fmt: skip
    env.reset(seed=0)
    full = np.array([1.0, 0.0], dtype=np.float32)
    events = 0
    xs = []
    for _ in range(120):
        _, _, _, _, info = env.step({"robot_0": full})
        events += info["robot_0"]["collisions_static"]
        xs.append(info["robot_0"]["pose"][0])
    assert events == 1
    # front face at the wall x = 10: centre at 10 - 0.35, within slop and solver tolerance
    assert abs(xs[-1] - (10.0 - 0.35)) < 0.03
    assert abs(xs[-1] - xs[-20]) < 1e-3
    assert info["robot_0"]["in_contact_static"]


def test_no_tunnelling_through_shelves_at_full_speed():
    env = acodwa_env.parallel_env(n_robots=16, max_cycles=400)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    occ = env.layout.grid.occupied
    while env.agents:
        acts = {a: np.array([1.0, rng.uniform(-1, 1)], np.float32) for a in env.agents}
        _, _, _, _, info = env.step(acts)
        for a in info:
            x, y, _ = info[a]["pose"]
            assert 0 < x < 30 and 0 < y < 30
            assert not occ[int(y), int(x)]
            assert info[a]["min_clearance"] > -0.05


def test_robot_robot_collision_counted_once_for_both():
    env = acodwa_env.parallel_env(
        layout="open_10x10", n_robots=2, max_cycles=100,
        tasks={"starts": [(3.0, 5.0, 0.0), (7.0, 5.0, math.pi)], "goals": [(9.5, 9.5), (0.5, 0.5)]},
    )  # fmt: skip
    env.reset(seed=0)
    go = np.array([0.0, 0.0], np.float32)  # v = 1 m/s
    tot = {"robot_0": 0, "robot_1": 0}
    for _ in range(60):
        _, _, _, _, info = env.step({"robot_0": go, "robot_1": go})
        for a in tot:
            tot[a] += info[a]["collisions_robot"]
    assert tot == {"robot_0": 1, "robot_1": 1}
    assert env.world.contacts.totals[:, 0].tolist() == [1, 1]


def test_lidar_matches_brute_force_reference():
    env = acodwa_env.parallel_env(n_robots=5, obstacles={"n_workers": 3, "n_carts": 2})
    env.reset(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(30):
        env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
    w = env.world
    poses = w.poses()
    bodies = w.bodies(poses)
    fast = w.scan(poses, bodies, np.ones(5, bool))
    g = env.layout.grid
    for i in range(5):
        ref = raycast_reference(
            tuple(poses[i]), w.angles, env.config.lidar.range, g.occupied, g.resolution,
            g.origin, bodies, owner=i, step=1e-3,
        )  # fmt: skip
        np.testing.assert_allclose(fast[i], ref, atol=2e-3)


def test_lidar_axis_aligned_exact():
    occ = np.zeros((10, 10), bool)
    occ[:, 8] = True
    angles = np.array([0.0, math.pi / 2, math.pi, -math.pi / 2])
    r = raycast(np.array([[2.5, 5.0, 0.0]]), np.ones(1, bool), angles, 20.0, occ, 1.0, 0.0, 0.0,
                np.zeros((0, 7)))  # fmt: skip
    np.testing.assert_allclose(r[0], [5.5, 5.0, 2.5, 5.0])


def test_pickle_mid_episode_continues_identically():
    env = acodwa_env.parallel_env(n_robots=4, obstacles={"n_workers": 2}, max_cycles=200)
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(40):
        env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
    clone = pickle.loads(pickle.dumps(env))
    acts = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents} for _ in range(60)]
    for act in acts:
        o1, r1, *_ = env.step(act)
        o2, r2, *_ = clone.step(act)
        assert r1 == r2
        for a in o1:
            np.testing.assert_array_equal(o1[a]["lidar"], o2[a]["lidar"])
            np.testing.assert_array_equal(o1[a]["pose"], o2[a]["pose"])


def test_goal_reached_terminates_and_parks():
    env = acodwa_env.parallel_env(
        layout="open_10x10", n_robots=1, max_cycles=200,
        tasks={"starts": [(2.0, 5.5, 0.0)], "goals": [(4.5, 5.5)], "min_distance": 0.0},
    )  # fmt: skip
    env.reset(seed=0)
    act = encode_action(1.0, 0.0, env.config.robot.limits)
    done = False
    for _ in range(100):
        _, _, term, _, info = env.step({"robot_0": act})
        if term["robot_0"]:
            done = True
            assert info["robot_0"]["reached_goal"]
            assert info["robot_0"]["reward_goal"] == env.config.rewards.goal
            break
    assert done and env.agents == []


def test_handling_mode_assigns_next_task():
    env = acodwa_env.parallel_env(
        n_robots=1, max_cycles=50,
        tasks={"mode": "handling", "starts": [(0.5, 0.5, 0.0)], "goals": [(0.5, 0.5)]},
    )  # fmt: skip
    env.reset(seed=0)
    _, _, term, _, info = env.step({"robot_0": -np.ones(2, np.float32)})
    assert not term["robot_0"]
    assert info["robot_0"]["tasks_completed"] == 1
    new_goal = info["robot_0"]["goal"]
    assert not np.allclose(new_goal, [0.5, 0.5])
    cell = env.layout.grid.world_to_cell(*new_goal)
    assert cell in {tuple(c) for c in env.layout.pickup_cells().tolist()} | {
        tuple(c) for c in env.layout.stations.tolist()
    }


@pytest.mark.parametrize("mode", ["obstacle", "remove"])
def test_finished_robots_mode(mode):
    env = acodwa_env.parallel_env(
        layout="open_10x10", n_robots=2, max_cycles=100, finished_robots=mode,
        tasks={"starts": [(2.0, 5.5, 0.0), (2.0, 1.5, 0.0)], "goals": [(2.0, 5.5), (9.5, 9.5)],
               "min_distance": 0.0},
    )  # fmt: skip
    env.reset(seed=0)
    env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert env.agents == ["robot_1"]
    bodies = env.world.bodies(env.world.poses())
    assert (0 in bodies[:, 6]) == (mode == "obstacle")


def _worker_before_a_standing_robot(patience: float | None) -> tuple[list[float], int]:
    """A worker walks at a robot that stands still; its distance to the robot per step, events."""
    env = acodwa_env.parallel_env(
        layout="open_10x10", n_robots=1, max_cycles=200,
        obstacles={"n_workers": 1, "patience": patience},
        tasks={"starts": [(5.5, 5.5, 0.0)], "goals": [(1.5, 1.5)], "min_distance": 0.0},
    )  # fmt: skip
    env.reset(seed=0)
    worker = env.world.obstacles[0]
    worker.body.position = (8.5, 5.5)
    worker.waypoints = [(1.5, 5.5)]  # straight through the robot
    stand = encode_action(0.0, 0.0, env.config.robot.limits)
    dist, events = [], 0
    for _ in range(150):
        _, _, _, _, info = env.step({"robot_0": stand})
        events += info["robot_0"]["collisions_obstacle"]
        x, y = worker.body.position
        dist.append(math.hypot(x - 5.5, y - 5.5))
    return dist, events


def test_a_worker_waits_for_a_standing_robot_then_walks_another_way():
    """Patience: a worker stops before a robot in its way and, after ``patience`` s, leaves.

    Without it (None) worker and robot stand face to face for the whole 15 s.
    """
    waits, events = _worker_before_a_standing_robot(None)
    assert events == 0
    assert max(waits[40:]) - min(waits[40:]) < 1e-9  # it stands for good
    assert 0.9 < waits[-1] < 1.2  # at its stopping distance
    leaves, events = _worker_before_a_standing_robot(2.0)
    assert events == 0
    assert min(leaves) > 0.6  # it walks round the robot, not into it (0.5 m: its side)
    assert leaves[:30] == waits[:30]  # the same until the patience runs out
    assert max(leaves[60:]) > waits[-1] + 1.0  # then it walks away
