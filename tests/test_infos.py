"""Step infos: flat fixed keys in the default numeric mode, nested views in the full mode."""

from __future__ import annotations

import math

import numpy as np
import pytest

import acodwa_env
from acodwa_env.env.infos import INFO_KEYS
from acodwa_env.kinematics import encode_action
from acodwa_env.sim.contacts import KINDS
from baselines.evaluation import EpisodeTask, PolicySpec, run_episode

torch = pytest.importorskip("torch")

# robot_0 and robot_1 arrive early (goals 1 m and 2 m straight ahead), robot_2 and robot_3 drive
# randomly until max_cycles; robot_2 starts facing a wall, so contacts occur.
EARLY = {
    "layout": "open_10x10",
    "n_robots": 4,
    "max_cycles": 200,
    "tasks": {
        "starts": [(2.0, 2.0, 0.0), (2.0, 5.0, 0.0), (9.0, 8.0, 0.0), (5.0, 8.0, math.pi / 2)],
        "goals": [(3.0, 2.0), (4.0, 5.0), (0.5, 0.5), (8.5, 0.5)],
    },
}


def _rollout(**fields):
    env = acodwa_env.parallel_env(EARLY, **fields)
    obs, infos = env.reset(seed=3)
    out = [(obs, None, None, None, infos)]
    rng = np.random.default_rng(0)
    ahead = encode_action(0.5, 0.0, env.config.robot.limits)
    while env.agents:
        acts = {a: rng.uniform(-1, 1, 2) for a in env.agents}
        acts |= {a: ahead for a in ("robot_0", "robot_1") if a in env.agents}
        out.append(env.step(acts))
    return env, out


def test_numeric_infos_have_fixed_keys_and_convert_to_tensors():
    _, steps = _rollout()
    assert len(steps) == 201
    finished_at = {}
    for k, (_, _, term, _, infos) in enumerate(steps):
        for a, info in infos.items():
            assert tuple(info) == INFO_KEYS, (k, a)
            for key, value in info.items():
                assert isinstance(value, (bool, int, float, np.ndarray)), (key, type(value))
                t = torch.as_tensor(value)
                assert t.dtype != torch.float16
                if isinstance(value, np.ndarray):
                    assert value.dtype == np.float64 and value.ndim == 1
            if term and term.get(a):
                finished_at[a] = k
    assert set(finished_at) == {"robot_0", "robot_1"}
    assert max(finished_at.values()) < 100
    infos = steps[-1][4]
    assert set(infos) == {"robot_2", "robot_3"}
    # a stacked per-key tensor over all agents of one step, as TorchRL builds it
    stacked = {k: torch.stack([torch.as_tensor(i[k]) for i in infos.values()]) for k in INFO_KEYS}
    assert stacked["pose"].shape == (2, 3)
    assert stacked["collisions_static"].dtype == torch.int64
    assert stacked["in_contact_robot"].dtype == torch.bool


def test_numeric_reset_infos_hold_no_context_but_the_env_does():
    env = acodwa_env.parallel_env(EARLY)
    _, infos = env.reset(seed=0)
    assert "context" not in infos["robot_0"]
    ctx = env.episode_context("robot_0")
    assert ctx.start == (2.0, 2.0, 0.0) and ctx.goal == (3.0, 2.0)


def test_full_mode_adds_nested_views_and_context_with_the_same_numbers():
    _, num = _rollout()
    env_f, full = _rollout(infos="full")
    assert len(num) == len(full)
    reset_full = full[0][4]
    for a, info in reset_full.items():
        assert info["context"] is env_f.episode_context(a)
    for (_, rn, _, _, in_), (_, rf, _, _, if_) in zip(num, full, strict=True):
        assert rn == rf  # rewards are the same in both modes, bit for bit
        for a, info in if_.items():
            assert set(info) - {"context"} == set(INFO_KEYS) | {
                "collisions", "in_contact", "reward_terms"
            }  # fmt: skip
            for k in INFO_KEYS:
                np.testing.assert_array_equal(info[k], in_[a][k])
            assert info["collisions"] == {k: info[f"collisions_{k}"] for k in KINDS}
            assert info["in_contact"] == {k: info[f"in_contact_{k}"] for k in KINDS}
            assert info["reward_terms"] == {
                t[len("reward_") :]: info[t] for t in INFO_KEYS if t.startswith("reward_")
            }
            if rf is not None and a in rf:
                assert rf[a] == pytest.approx(sum(info["reward_terms"].values()), abs=0)
    events = sum(i[f"collisions_{k}"] for s in num for i in s[4].values() for k in KINDS)
    assert events > 0


def test_evaluation_rows_are_the_same_in_either_info_mode():
    spec = PolicySpec(spec="acodwa_env.policy:RandomPolicy")
    env = {"layout": "open_10x10", "n_robots": 2, "max_cycles": 40}
    rows = {}
    for mode in ("numeric", "full"):
        res = run_episode(EpisodeTask("open", env | {"infos": mode}, spec, 4))
        assert res.error is None
        rows[mode] = [{k: v for k, v in r.items() if "wall" not in k} for r in res.rows]
    assert rows["numeric"] == rows["full"]


def test_unknown_info_mode_is_a_config_error():
    from acodwa_env.errors import ConfigError

    with pytest.raises(ConfigError, match="infos"):
        acodwa_env.parallel_env(infos="tensors")
