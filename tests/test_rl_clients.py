"""PettingZoo's AEC conversions over whole episodes with robots finishing early."""

from __future__ import annotations

import math

import numpy as np
from pettingzoo.utils.conversions import aec_to_parallel, parallel_to_aec

import acodwa_env
from acodwa_env.kinematics import encode_action

# robots 0 and 1 arrive early (goals 1 m and 2 m ahead), robot 2 drives randomly until max_cycles
EARLY = {
    "layout": "open_10x10",
    "n_robots": 3,
    "max_cycles": 80,
    "tasks": {
        "starts": [(2.0, 2.0, 0.0), (2.0, 5.0, 0.0), (6.0, 8.0, math.pi / 2)],
        "goals": [(3.0, 2.0), (4.0, 5.0), (8.5, 0.5)],
    },
}


def _actions(env):
    """One action per agent per cycle: straight ahead for robots 0 and 1, random for robot 2."""
    rng = np.random.default_rng(0)
    ahead = encode_action(0.5, 0.0, acodwa_env.parallel_env(EARLY).config.robot.limits)
    return [
        {"robot_0": ahead, "robot_1": ahead, "robot_2": rng.uniform(-1, 1, 2).astype(np.float32)}
        for _ in range(EARLY["max_cycles"])
    ]


def _parallel_rollout(env):
    obs, infos = env.reset(seed=1)
    steps = [(obs, None, None, None, infos)]
    for acts in _actions(env):
        if not env.agents:
            break
        steps.append(env.step({a: acts[a] for a in env.agents}))
    return steps


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], dict):
            _same(a[k], b[k])
        else:
            np.testing.assert_array_equal(a[k], b[k])


def test_parallel_to_aec_replays_the_parallel_episode_turn_by_turn():
    ref = _parallel_rollout(acodwa_env.parallel_env(EARLY))
    acts = _actions(None)
    aec = parallel_to_aec(acodwa_env.parallel_env(EARLY))
    aec.reset(seed=1)
    turns = dict.fromkeys(aec.possible_agents, 0)
    finished = {}
    for agent in aec.agent_iter():
        obs, reward, term, trunc, info = aec.last()
        k = turns[agent]  # parallel steps this agent has been through
        np.testing.assert_array_equal(obs["lidar"], ref[k][0][agent]["lidar"])
        np.testing.assert_array_equal(info["pose"], ref[k][4][agent]["pose"])
        if k:
            assert reward == ref[k][1][agent]
            assert (term, trunc) == (ref[k][2][agent], ref[k][3][agent])
        if term or trunc:
            finished[agent] = k
            aec.step(None)
            continue
        aec.step(acts[k][agent])
        turns[agent] += 1
    assert finished["robot_0"] < finished["robot_1"] < finished["robot_2"] == len(ref) - 1
    assert not ref[finished["robot_2"]][2]["robot_2"]  # truncated at max_cycles, not arrived


def test_aec_to_parallel_of_the_wrapped_aec_env_equals_the_parallel_env():
    ref = _parallel_rollout(acodwa_env.parallel_env(EARLY))
    # acodwa_env.env() adds PettingZoo's wrappers, so aec_to_parallel really converts back
    round_trip = aec_to_parallel(acodwa_env.env(EARLY))
    assert not isinstance(round_trip, acodwa_env.WarehouseEnv)
    got = _parallel_rollout(round_trip)
    assert len(got) == len(ref)
    for (o, r, te, tr, i), (ro, rr, rte, rtr, ri) in zip(got, ref, strict=True):
        assert (r, te, tr) == (rr, rte, rtr)
        _same(o, ro)
        _same(i, ri)
