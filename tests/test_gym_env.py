"""The single-robot Gymnasium env: Gymnasium's and SB3's checkers, SB3 PPO, determinism."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import acodwa_env
from acodwa_env.env.infos import INFO_KEYS
from acodwa_env.errors import ActionError, ConfigError
from acodwa_env.policy import RandomPolicy

SMALL = {"layout": "small_warehouse_12x12", "max_cycles": 120}


@pytest.mark.parametrize("observation", ["dict", "flat"])
def test_gymnasium_check_env_passes(observation):
    env = gymnasium.make(
        acodwa_env.GYM_ENV_ID, config=SMALL, observation=observation, n_robots=3,
        others=RandomPolicy,
    )  # fmt: skip
    check_env(env.unwrapped)  # through make: also the render modes, from the spec


def test_sb3_check_env_passes():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    sb3_check_env(acodwa_env.gym_env(SMALL), warn=True)
    sb3_check_env(acodwa_env.gym_env(SMALL, observation="flat", n_robots=2, others=RandomPolicy))


@pytest.mark.slow  # about 8 s alone, 15 s on a loaded 2-core machine
def test_sb3_ppo_trains_2000_steps_on_the_dict_env():
    from stable_baselines3 import PPO

    env = acodwa_env.gym_env(SMALL, n_robots=2, others=RandomPolicy)
    model = PPO(
        "MultiInputPolicy", env, n_steps=500, batch_size=100, n_epochs=2, seed=0, device="cpu"
    )
    model.learn(total_timesteps=2000)
    assert model.num_timesteps >= 2000
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))


def _episode(env, seed):
    out = []
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    done = False
    while not done:
        obs, rew, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        out.append((obs.tobytes(), rew, term, trunc, info["pose"].tobytes()))
        done = term or trunc
    return out


def test_reset_seed_gives_the_same_full_rollout():
    def make():
        return acodwa_env.gym_env(SMALL, observation="flat", n_robots=4, others=RandomPolicy)

    a, b = make(), make()
    first = _episode(a, 5)
    assert len(first) == 120 and first[-1][3]  # truncated at max_cycles
    assert first == _episode(b, 5)
    assert _episode(a, 6) != first
    # reset() without a seed continues the seeded sequence deterministically
    a.reset(seed=9)
    b.reset(seed=9)
    assert _episode(a, None) == _episode(b, None)


def test_single_robot_info_is_robot_0_numeric_info():
    env = acodwa_env.gym_env(SMALL)
    _, info = env.reset(seed=0)
    assert tuple(info) == INFO_KEYS
    assert env.warehouse.possible_agents == ["robot_0"]
    assert env.episode_context().agent == "robot_0"


def test_other_robots_move_under_their_policy_until_robot_0_ends():
    env = acodwa_env.gym_env(SMALL, n_robots=3, others=RandomPolicy)
    env.reset(seed=2)
    before = env.warehouse.world.poses()[1:].copy()
    for _ in range(10):
        env.step(np.zeros(2, np.float32))
    assert not np.allclose(env.warehouse.world.poses()[1:], before)


def test_bad_arguments_and_misuse_raise_clear_errors():
    with pytest.raises(ConfigError, match="others="):
        acodwa_env.gym_env(n_robots=4)
    with pytest.raises(ConfigError, match="not callable"):
        acodwa_env.gym_env(n_robots=2, others=RandomPolicy())
    with pytest.raises(ConfigError, match="returned int"):
        acodwa_env.gym_env(n_robots=2, others=lambda: 3)
    env = acodwa_env.gym_env(SMALL)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=0)
    with pytest.raises(ActionError, match="shape"):
        env.step(np.zeros(3, np.float32))
