"""TorchRL's PettingZooWrapper on the unmodified env: specs, rollouts with early finishers."""

from __future__ import annotations

import math

import numpy as np
import pytest

import acodwa_env
from acodwa_env.env.infos import INFO_KEYS
from acodwa_env.kinematics import encode_action

pytest.importorskip(
    "torchrl", reason="TorchRL is not installed (pip install -e '.[torchrl]'), see docs/rl.md"
)
import torch  # after the skip: torchrl brings torch
from tensordict.nn import TensorDictModule
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

# robots 0-2 face goals 1, 2 and 4 m ahead and arrive early; robot_3 drives into the north wall
# and stays there until max_cycles.
EARLY = {
    "layout": "open_10x10",
    "n_robots": 4,
    "max_cycles": 100,
    "observation": "flat",
    "tasks": {
        "starts": [(2.0, 2.0, 0.0), (2.0, 4.0, 0.0), (2.0, 6.0, 0.0), (5.0, 8.0, math.pi / 2)],
        "goals": [(3.0, 2.0), (4.0, 4.0), (6.0, 6.0), (8.5, 0.5)],
    },
}


def test_wrapper_specs_and_a_random_rollout_as_a_user_would_write_them():
    env = PettingZooWrapper(
        env=acodwa_env.parallel_env(n_robots=4, observation="flat"), use_mask=True
    )
    check_env_specs(env)
    td = env.rollout(20)
    assert td["robot", "observation"].shape == (20, 4, 40)
    assert set(td["next", "robot", "info"].keys()) == set(INFO_KEYS)


def test_rollout_with_robots_finishing_early_masks_them_and_matches_the_env():
    # done_on_any=False: the episode goes on while some robots still drive (TorchRL's default
    # for parallel envs resets as soon as one robot is done).
    env = PettingZooWrapper(env=acodwa_env.parallel_env(EARLY), use_mask=True, done_on_any=False)
    check_env_specs(env)
    ahead = encode_action(0.5, 0.0, env.config.robot.limits)
    forward = TensorDictModule(
        lambda obs: torch.as_tensor(ahead).expand(*obs.shape[:-1], 2).clone(),
        in_keys=[("robot", "observation")],
        out_keys=[("robot", "action")],
    )
    td = env.rollout(200, policy=forward)
    assert td.shape == (100,)  # stops when every robot is done: robot_3's truncation
    assert bool(td["next", "done"][-1])
    mask = td["robot", "mask"]  # (steps, robots): True while the robot drives
    arrival = (~mask).int().argmax(0)[:3].tolist()
    assert 0 < arrival[0] < arrival[1] < arrival[2] < 100
    assert mask[:, 3].all()
    info = td["next", "robot", "info"]
    for i, k in enumerate(arrival):
        assert info["reached_goal"][k - 1, i] == 1
        assert info["reward_goal"][k - 1, i] == env.config.rewards.goal
        assert torch.all(td["next", "robot", "reward"][k:, i] == 0)
    assert info["in_contact_static"][-1, 3] == 1
    # the same actions on the bare PettingZoo env give the same rewards
    bare = acodwa_env.parallel_env(EARLY)
    bare.reset(seed=0)
    returns = np.zeros(4)
    while bare.agents:
        _, rew, _, _, _ = bare.step({a: ahead for a in bare.agents})
        for a, r in rew.items():
            returns[bare.agent_name_mapping[a]] += r
    got = td["next", "robot", "reward"].sum(0).squeeze(-1).double().numpy()
    np.testing.assert_allclose(got, returns, rtol=1e-5, atol=1e-4)
