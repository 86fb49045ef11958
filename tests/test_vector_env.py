"""The vector env: rollouts equal K independent parallel envs bit for bit; SB3 VecEnv checks."""

from __future__ import annotations

import numpy as np
import pytest

import acodwa_env
from acodwa_env.errors import ActionError, ConfigError

SMALL = "configs/env/small_open.yaml"


def _goal_seeking(obs, n_rays: int, flat: bool, rng: np.random.Generator) -> np.ndarray:
    """Steers every slot towards its goal with noise, so robots finish at different steps."""
    goal = obs[:, n_rays : n_rays + 2] if flat else obs["goal"]
    heading = np.arctan2(goal[:, 1], goal[:, 0])
    act = np.column_stack([np.cos(heading), np.clip(2.0 * heading, -1, 1)])
    return np.clip(act + rng.normal(0, 0.3, act.shape), -1, 1)


def _rows(obs, slot: int):
    return {k: v[slot] for k, v in obs.items()} if isinstance(obs, dict) else obs[slot]


def _same_bits(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same_bits(a[k], b[k]) for k in a)
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _zero(space_sample):
    if isinstance(space_sample, dict):
        return {k: np.zeros_like(v) for k, v in space_sample.items()}
    return np.zeros_like(space_sample)


def _compare_rollout(config, k: int, steps: int, seed: int = 3, **over) -> dict[str, int]:
    """Steps the vector env and K parallel envs side by side; returns event counts."""
    venv = acodwa_env.vector_env(num_envs=k, config=config, **over)
    refs = [acodwa_env.parallel_env(config, **over) for _ in range(k)]
    n = venv.n_robots
    flat = venv.config.observation == "flat"
    n_rays = venv.config.lidar.n_rays
    obs, _ = venv.reset(seed=seed)
    for c, env in enumerate(refs):
        ref_obs, _ = env.reset(seed=seed + c)
        for i, a in enumerate(env.possible_agents):
            assert _same_bits(_rows(obs, c * n + i), ref_obs[a])
    rng = np.random.default_rng(0)
    counts = {"finished": 0, "copy_resets": 0, "zero_slot_steps": 0}
    for _ in range(steps):
        actions = _goal_seeking(obs, n_rays, flat, rng)
        obs, rew, term, trunc, info = venv.step(actions)
        assert rew.dtype == np.float64 and term.dtype == bool and trunc.dtype == bool
        for c, env in enumerate(refs):
            live = list(env.agents)
            acts = {a: actions[c * n + env.agent_name_mapping[a]] for a in live}
            r_obs, r_rew, r_term, r_trunc, _ = env.step(acts)
            reset = not env.agents
            if reset:
                counts["copy_resets"] += 1
                next_obs, _ = env.reset()
            for i, a in enumerate(env.possible_agents):
                s = c * n + i
                if a in live:
                    assert rew[s].tobytes() == np.float64(r_rew[a]).tobytes()
                    assert term[s] == r_term[a] and trunc[s] == r_trunc[a]
                    ended = r_term[a] or r_trunc[a]
                    if ended:
                        counts["finished"] += 1
                        assert info["_final_obs"][s]
                        assert _same_bits(_rows(info["final_obs"], s), r_obs[a])
                    if reset:
                        assert _same_bits(_rows(obs, s), next_obs[a])
                    elif ended:
                        assert _same_bits(_rows(obs, s), _zero(r_obs[a]))
                    else:
                        assert _same_bits(_rows(obs, s), r_obs[a])
                else:  # a zero slot: zero reward; it ends only with its copy
                    counts["zero_slot_steps"] += 1
                    assert rew[s] == 0.0 and not trunc[s]
                    assert term[s] == reset
                    if reset:
                        assert _same_bits(_rows(obs, s), next_obs[a])
                        assert _same_bits(_rows(info["final_obs"], s), _zero(next_obs[a]))
                    else:
                        assert _same_bits(_rows(obs, s), _zero(_rows(obs, s)))
    return counts


def test_rollouts_equal_independent_parallel_envs_across_autoresets():
    counts = _compare_rollout(SMALL, k=3, steps=450, observation="flat", max_cycles=120)
    # the comparison went through staggered finishes, zero slots and copy resets
    assert counts["finished"] >= 12 and counts["copy_resets"] >= 6
    assert counts["zero_slot_steps"] > 0


def test_rollouts_equal_with_dict_obs_workers_noise_and_collision_ends():
    counts = _compare_rollout(
        None, k=2, steps=140, n_robots=4, max_cycles=60, terminate_on_collision=True,
        obstacles={"n_workers": 2, "n_carts": 1}, lidar={"noise_std": 0.05},
    )  # fmt: skip
    assert counts["copy_resets"] >= 2


def test_rollouts_equal_in_handling_mode():
    counts = _compare_rollout(
        SMALL, k=2, steps=200, observation="flat", max_cycles=90, tasks={"mode": "handling"}
    )
    assert counts["copy_resets"] >= 2


def test_full_infos_equal_the_parallel_env_infos():
    venv = acodwa_env.vector_env(num_envs=2, config=SMALL, infos="full", observation="flat")
    ref = acodwa_env.parallel_env(SMALL, observation="flat")
    venv.reset(seed=5)
    ref.reset(seed=6)
    rng = np.random.default_rng(1)
    for _ in range(30):
        actions = rng.uniform(-1, 1, (venv.num_envs, 2))
        _, _, _, _, info = venv.step(actions)
        _, _, _, _, r_info = ref.step({a: actions[2 + i] for i, a in enumerate(ref.agents)})
        for i, a in enumerate(ref.possible_agents):
            got, want = info["agents"][2 + i], r_info[a]
            assert got.keys() == want.keys()
            for key in want:
                assert _same_bits(got[key], want[key]), key


def test_reset_seeding_rule_and_repeatability():
    venv = acodwa_env.vector_env(num_envs=3, config=SMALL, observation="flat")
    a, _ = venv.reset(seed=10)
    b, _ = venv.reset(seed=[10, 11, 12])
    assert _same_bits(a, b)
    single, _ = acodwa_env.parallel_env(SMALL, observation="flat").reset(seed=12)
    assert _same_bits(a[4], single["robot_0"])
    with pytest.raises(ConfigError, match="seed"):
        venv.reset(seed=[1, 2])


@pytest.mark.parametrize("bad", [0, -2, 2.5, "4", True, None])
def test_bad_num_envs_is_a_config_error_naming_value_and_fix(bad):
    with pytest.raises(ConfigError, match=r"num_envs=.*int >= 1"):
        acodwa_env.vector_env(num_envs=bad, config=SMALL)


def test_bad_actions_are_action_errors():
    venv = acodwa_env.vector_env(num_envs=2, config=SMALL)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((4, 2)))
    venv.reset(seed=0)
    with pytest.raises(ActionError, match=r"\(4, 2\)"):
        venv.step(np.zeros((3, 2)))
    bad = np.zeros((4, 2))
    bad[1, 0] = np.nan
    with pytest.raises(ActionError, match=r"slots \[1\]"):
        venv.step(bad)


# ---------------------------------------------------------------------------- SB3 adapter
sb3 = pytest.importorskip("stable_baselines3")


def _sb3_env(**kw):
    from agents.vec_env import WarehouseVecEnv

    return WarehouseVecEnv(num_envs=2, config=SMALL, observation="flat", max_cycles=40, **kw)


def test_sb3_vec_env_spaces_shapes_and_autoreset_infos():
    venv = _sb3_env()
    venv.seed(4)
    obs = venv.reset()
    assert venv.num_envs == 4
    assert obs.shape == (4, *venv.observation_space.shape) and obs.dtype == np.float32
    assert venv.observation_space.contains(obs[0])
    assert venv.action_space.shape == (2,)
    ended = 0
    for _ in range(45):
        venv.step_async(np.stack([venv.action_space.sample() for _ in range(4)]))
        obs, rew, dones, infos = venv.step_wait()
        assert obs.shape == (4, 40) and rew.shape == (4,) and dones.shape == (4,)
        assert rew.dtype == np.float32 and dones.dtype == bool and len(infos) == 4
        assert all(venv.observation_space.contains(o) for o in obs)
        for s in np.flatnonzero(dones):
            ended += 1
            assert infos[s]["terminal_observation"].shape == (40,)
            assert "TimeLimit.truncated" in infos[s]
    assert ended >= 4  # max_cycles=40 truncated every copy at least once
    assert venv.env_is_wrapped(object) == [False] * 4
    assert venv.get_attr("render_mode") == [None] * 4
    assert venv.get_attr("max_cycles", [0, 3]) == [40, 40]
    venv.set_attr("tag", 1)
    assert venv.env_method("episode_context", "robot_1", indices=[3])[0].agent == "robot_1"
    venv.close()


@pytest.mark.parametrize("bootstrap", [False, True])
def test_sb3_truncation_is_bootstrapped_only_on_request(bootstrap):
    venv = _sb3_env(bootstrap_truncated=bootstrap)
    venv.seed(0)
    venv.reset()
    still = np.tile([-1.0, 0.0], (4, 1))  # v = v_min = 0: no arrival, only truncations
    flags = []
    for _ in range(41):
        _, _, dones, infos = venv.step(still)
        flags += [infos[s]["TimeLimit.truncated"] for s in np.flatnonzero(dones)]
    assert len(flags) == 4 and all(f is bootstrap for f in flags)


def test_sb3_vec_env_seed_repeats_and_copies_get_s_plus_i():
    a, b = _sb3_env(), _sb3_env()
    a.seed(7)
    b.seed(7)
    assert np.array_equal(a.reset(), b.reset())
    single, _ = acodwa_env.parallel_env(SMALL, observation="flat").reset(seed=8)
    a.seed(7)
    assert np.array_equal(a.reset()[2], single["robot_0"])


def test_sb3_process_batches_equal_the_in_process_vec_env():
    from agents.vec_env import make_native_vec_env

    one = make_native_vec_env(4, SMALL, seed=3, processes=1, observation="flat", max_cycles=30)
    two = make_native_vec_env(4, SMALL, seed=3, processes=2, observation="flat", max_cycles=30)
    try:
        assert two.num_envs == one.num_envs == 8
        assert np.array_equal(one.reset(), two.reset())
        rng = np.random.default_rng(0)
        for _ in range(35):
            act = rng.uniform(-1, 1, (8, 2))
            o1, r1, d1, i1 = one.step(act)
            o2, r2, d2, i2 = two.step(act)
            assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
            for s in np.flatnonzero(d1):
                assert np.array_equal(i1[s]["terminal_observation"], i2[s]["terminal_observation"])
    finally:
        one.close()
        two.close()


def test_ppo_runs_a_few_hundred_steps_on_the_vec_env():
    from stable_baselines3 import PPO

    venv = _sb3_env()
    venv.seed(0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(512)
    assert model.num_timesteps >= 512
    venv.close()
