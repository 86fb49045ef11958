"""PettingZoo conformance of the warehouse env (default and paper layouts, 1/4/16 robots)."""

import sys

import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, render_test

import acodwa_env
from acodwa_env.sim.contacts import KINDS


@pytest.mark.parametrize(
    ("layout", "n_robots"),
    [("small_warehouse_12x12", 1), ("small_warehouse_12x12", 4), ("paper_30x30", 1),
     ("paper_30x30", 4), ("paper_30x30", 16)],
)  # fmt: skip
def test_parallel_api(layout, n_robots):
    env = acodwa_env.parallel_env(layout=layout, n_robots=n_robots, obstacles={"n_workers": 2})
    parallel_api_test(env, num_cycles=200)


@pytest.mark.parametrize("n_robots", [1, 4, 16])
def test_aec_api(n_robots):
    env = acodwa_env.env(n_robots=n_robots, max_cycles=50)
    api_test(env, num_cycles=60)


def test_max_cycles():
    max_cycles_test(sys.modules["acodwa_env"])


def test_render():
    render_test(lambda render_mode=None: acodwa_env.env(n_robots=4, render_mode=render_mode))


def test_registry_make():
    from pettingzoo import make

    env = make("parallel", acodwa_env.ENV_ID, n_robots=2)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"robot_0", "robot_1"}


@pytest.mark.parametrize("observation", ["dict", "flat"])
def test_observations_inside_space_every_step(observation):
    env = acodwa_env.parallel_env(
        n_robots=6, observation=observation, max_cycles=300,
        obstacles={"n_workers": 3, "n_carts": 1}, lidar={"noise_std": 0.05},
    )  # fmt: skip
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    steps = 0
    while env.agents:
        for a, o in obs.items():
            assert env.observation_space(a).contains(o), (a, o)
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, *_ = env.step(acts)
        steps += 1
    assert steps == 300
    assert env.state_space.contains(env.state())


def _rollout(seed, steps=520):
    env = acodwa_env.parallel_env(
        n_robots=6, max_cycles=steps, obstacles={"n_workers": 3}, lidar={"noise_std": 0.02},
        tasks={"mode": "handling"},
    )  # fmt: skip
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(42)
    out = []
    while env.agents:
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, info = env.step(acts)
        for a in sorted(obs):
            o = obs[a]
            out.append(
                (a, o["lidar"].tobytes(), o["pose"].tobytes(), rew[a], term[a], trunc[a],
                 tuple(info[a][f"collisions_{k}"] for k in KINDS), info[a]["tasks_completed"])
            )  # fmt: skip
    return out


def test_full_rollout_determinism():
    a = _rollout(7)
    b = _rollout(7)
    assert len(a) >= 520 * 6
    assert a == b
    assert _rollout(8) != a


def test_reset_seed_sequence_is_reproducible():
    env = acodwa_env.parallel_env(n_robots=3)
    env.reset(seed=5)
    first = [(env.reset(), env.episode_context("robot_0").start)[1] for _ in range(3)]
    env.reset(seed=5)
    second = [(env.reset(), env.episode_context("robot_0").start)[1] for _ in range(3)]
    assert first == second
    assert len(set(first)) == 3


def test_noise_does_not_move_spawns():
    a = acodwa_env.parallel_env(n_robots=4)
    b = acodwa_env.parallel_env(n_robots=4, lidar={"noise_std": 0.1})
    a.reset(seed=11)
    b.reset(seed=11)
    for k in a.agents:
        assert a.episode_context(k).start == b.episode_context(k).start
        assert a.episode_context(k).goal == b.episode_context(k).goal
