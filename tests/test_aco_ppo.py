"""aco_ppo: the robot's own ACO path in the observation, path-progress reward, checkpoint checks."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("supersuit")

import acodwa_env
from acodwa_env.env import WarehouseEnv
from acodwa_env.errors import CheckpointError, ConfigError
from agents.config import load_train_config
from agents.path_env import PathFollowEnv
from agents.path_following import PathFollower, n_features
from agents.ppo import ACOPPOPolicy, PPOPolicy
from agents.train import train

ROOT = Path(__file__).resolve().parent.parent
#: a short ACO keeps the tests fast; the shipped config plans with aco_dwa's 800 iterations
FAST = {"global_planner.params.n_iterations": 30, "global_planner.params.n_ants": 10}
ENV = {"layout": "small_warehouse_12x12", "n_robots": 2, "max_cycles": 40,
       "tasks": {"mode": "handling"}}  # fmt: skip
TINY: dict[str, Any] = {
    "name": "tiny_aco_ppo",
    "agent": "aco_ppo",
    "env": "configs/env/default.yaml",
    "env_overrides": ENV | {"rewards.progress": 0.0},
    "total_timesteps": 256,
    "n_envs": 2,
    "num_cpus": 2,
    "checkpoint_every": 128,
    "progress_bar": False,
    "path": {"planner_overrides": FAST, "n_waypoints": 4},
    "ppo": {"n_steps": 32, "batch_size": 64, "n_epochs": 1},
    "eval": {"every": 128, "n_episodes": 1},
}


@pytest.fixture(autouse=True)
def _cwd(monkeypatch):
    monkeypatch.chdir(ROOT)  # configs/env paths are relative to the repository root


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("aco_ppo") / "run"
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        train(load_train_config(TINY | {"output": str(out)}))
    return out


def _context(seed: int = 0, **over: Any) -> tuple[WarehouseEnv, Any]:
    env = WarehouseEnv(ENV | over, overrides=["observation=dict"])
    obs, _ = env.reset(seed=seed)
    return env, obs


def _with_metadata(src: Path, dst: Path, edit: Any) -> Path:
    """A copy of the checkpoint whose ``acodwa`` metadata ``edit`` changed in place."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            body = zin.read(item.filename)
            if item.filename == "data":
                d = json.loads(body)
                edit(d["acodwa"])
                body = json.dumps(d).encode()
            zout.writestr(item, body)
    return dst


def _observation_at(template: dict, goal: Any, x: float, y: float, th: float) -> dict:
    """A dict observation at pose (x, y, th), standing, with the world ``goal``."""
    gx, gy = goal[0] - x, goal[1] - y
    c, s = np.cos(th), np.sin(th)
    return dict(
        template,
        pose=np.array([x, y, th], np.float32),
        velocity=np.array([0.5, 0.0], np.float32),
        goal=np.array([c * gx + s * gy, -s * gx + c * gy], np.float32),
    )


def test_follower_waypoints_and_progress_follow_the_plan():
    env, obs = _context()
    ctx = env.episode_context("robot_0")
    f = PathFollower("aco_dwa", FAST, n_waypoints=3, spacing=1.0)
    f.reset(ctx, seed=0)
    assert f.path is not None and f.n_plans == 1
    np.testing.assert_allclose(f.path[-1], ctx.goal)
    (x0, y0), (x1, y1) = f.path[0], f.path[1]
    th = float(np.arctan2(y1 - y0, x1 - x0))
    assert f.update(_observation_at(obs["robot_0"], ctx.goal, x0, y0, th)) == pytest.approx(0)
    feats = f.features(np.array([x0, y0, th]))
    assert feats.shape == (n_features(3),) and np.all(np.abs(feats) <= 1)
    assert feats[-1] == 0.0  # no progress yet
    # facing along the first segment: the first waypoint lies 1 m straight ahead (3 m scale)
    if np.hypot(x1 - x0, y1 - y0) >= 1.0:
        np.testing.assert_allclose(feats[:2] * 3.0, [1.0, 0.0], atol=1e-5)
    # driving 0.5 m along the first segment gains 0.5 m of progress
    step = 0.5 / np.hypot(x1 - x0, y1 - y0)
    x, y = x0 + step * (x1 - x0), y0 + step * (y1 - y0)
    assert f.update(_observation_at(obs["robot_0"], ctx.goal, x, y, th)) == pytest.approx(0.5)
    assert 0 < f.features(np.array([x, y, th]))[-1] == pytest.approx(0.5 / f.length)
    # stepping 0.2 m sideways off the path loses 0.2 m (the distance to go grows)
    if np.hypot(x1 - x0, y1 - y0) >= 1.0:
        side = np.array([-(y1 - y0), x1 - x0]) / np.hypot(x1 - x0, y1 - y0)
        xs, ys = np.array([x, y]) + 0.2 * side
        assert f.update(_observation_at(obs["robot_0"], ctx.goal, xs, ys, th)) == pytest.approx(
            -0.2
        )


def test_new_goal_replans_and_the_cache_reuses_plans(monkeypatch):
    import agents.path_following

    monkeypatch.setattr(agents.path_following, "_PLAN_CACHE", {})
    env, obs = _context(seed=3)
    ctx = env.episode_context("robot_0")
    a = PathFollower("aco_dwa", FAST, cache=True)
    a.reset(ctx, seed=1)
    b = PathFollower("aco_dwa", FAST, cache=True)
    b.reset(ctx, seed=2)
    assert (a.n_plans, a.n_cache_hits) == (1, 0)
    assert (b.n_plans, b.n_cache_hits) == (0, 1)
    np.testing.assert_allclose(a.path, b.path)
    uncached = PathFollower("aco_dwa", FAST)
    uncached.reset(ctx, seed=2)
    assert (uncached.n_plans, uncached.n_cache_hits) == (1, 0)
    # a goal 3 m away from the planned one (the env's handling mode moves it) plans again
    o = dict(obs["robot_0"])
    o["goal"] = o["goal"] + np.array([3.0, 0.0], np.float32)
    before = uncached.n_plans
    assert uncached.update(o) == 0.0  # no progress is credited on the step that replans
    assert uncached.n_plans == before + 1


def test_path_env_adds_path_features_and_progress_reward():
    over = ENV | {"rewards": {"progress": 0.0}}
    penv = PathFollowEnv(over, planner_overrides=FAST, n_waypoints=4, path_reward=2.0)
    bare = WarehouseEnv(over, overrides=["observation=dict"])
    obs, _ = penv.reset(seed=5)
    bare.reset(seed=5)
    assert obs["robot_0"].shape == (32 + 8 + n_features(4),)
    assert penv.observation_space("robot_0").contains(obs["robot_0"])
    gained = 0.0
    for _ in range(30):  # steer at the first waypoint (features 40-41) at 0.6 m/s
        acts = {
            a: np.array([-0.4, np.clip(np.arctan2(obs[a][41], obs[a][40]), -1, 1)], np.float32)
            for a in penv.agents
        }
        obs, rew, _, _, infos = penv.step(acts)
        _, rew_bare, _, _, _ = bare.step(acts)
        for a in rew:
            gain = infos[a]["path_progress"]
            assert rew[a] == pytest.approx(rew_bare[a] + 2.0 * gain, abs=1e-9)
            gained += gain
    assert gained > 1.0  # steering at the waypoints makes progress along the plans


def test_tiny_train_checkpoint_metadata_and_runner(tiny_run):
    from baselines.evaluation import EpisodeTask, PolicySpec, run_episode

    ckpt = tiny_run / "final_model.zip"
    pol = ACOPPOPolicy(checkpoint=ckpt, planner_overrides=FAST)
    assert pol.meta["kind"] == "aco_ppo" and pol.meta["path"]["n_waypoints"] == 4
    assert pol.meta["obs_dim"] == 32 + 8 + n_features(4)
    spec = PolicySpec(spec=f"aco_ppo:{ckpt}", params={"planner_overrides": FAST})
    rows = [run_episode(EpisodeTask("tiny", ENV, spec, 7)).rows for _ in range(2)]
    assert all(r["status"] == "ok" for r in rows[0]) and len(rows[0]) == 2
    assert [r["path_length"] for r in rows[0]] == [r["path_length"] for r in rows[1]]


def test_planner_config_builds_the_learned_policy(tiny_run, tmp_path):
    from baselines.registry import make_policy

    cfg = tmp_path / "learned.yaml"
    cfg.write_text(
        "policy: checkpoint\ncheckpoint:\n  scheme: aco_ppo\n"
        f"  path: {tiny_run / 'final_model.zip'}\n"
        "  params: {planner_overrides: {global_planner.params.n_iterations: 30}}\n"
    )
    pol = make_policy(str(cfg))
    assert isinstance(pol, ACOPPOPolicy)
    env, obs = _context()
    pol.reset(env.episode_context("robot_0"), seed=0)
    assert pol.act(obs["robot_0"]).shape == (2,)
    cfg.write_text("policy: checkpoint\n")
    with pytest.raises(ConfigError, match="needs checkpoint"):
        make_policy(str(cfg))
    cfg.write_text("policy: checkpoint\ncheckpoint: {scheme: sac, path: x.zip}\n")
    with pytest.raises(ConfigError, match=r"unknown checkpoint scheme 'sac'"):
        make_policy(str(cfg))
    cfg.write_text("policy: checkpoint\ncheckpoint: {scheme: aco_ppo, path: nope/none.zip}\n")
    with pytest.raises(CheckpointError, match="does not exist"):
        make_policy(str(cfg))


def test_other_observation_layouts_are_checkpoint_errors(tiny_run, tmp_path):
    ckpt = tiny_run / "final_model.zip"
    with pytest.raises(CheckpointError, match=r"path\.n_waypoints=4, asked for n_waypoints=5"):
        ACOPPOPolicy(checkpoint=ckpt, n_waypoints=5)
    pol = ACOPPOPolicy(checkpoint=ckpt, n_waypoints=4, planner_overrides=FAST)
    env, _ = _context(**{"lidar": {"n_rays": 16}})
    with pytest.raises(CheckpointError, match=r"lidar\.n_rays: checkpoint 32, env 16"):
        pol.reset(env.episode_context("robot_0"), seed=0)

    def other_k(meta: dict) -> None:
        meta["path"]["n_waypoints"] = 6

    with pytest.raises(CheckpointError, match=r"obs_dim=49 does not match .* 6 waypoints"):
        ACOPPOPolicy(checkpoint=_with_metadata(ckpt, tmp_path / "k.zip", other_k))

    def no_plan(meta: dict) -> None:
        del meta["path"]

    with pytest.raises(CheckpointError, match="no path settings"):
        ACOPPOPolicy(checkpoint=_with_metadata(ckpt, tmp_path / "p.zip", no_plan))
    with pytest.raises(CheckpointError, match=r"holds a 'aco_ppo' agent, not 'ppo'.*ACOPPOPolicy"):
        PPOPolicy(checkpoint=ckpt)


def test_planners_without_a_global_path_are_config_errors():
    with pytest.raises(ConfigError, match=r"planner 'dwa' has no global_planner"):
        PathFollower("dwa")
    with pytest.raises(ConfigError, match="unknown policy 'no_such_planner'"):
        PathFollower("no_such_planner")
    with pytest.raises(ConfigError, match="n_waypoints"):
        PathFollower("aco_dwa", n_waypoints=0)
    with pytest.raises(ConfigError, match=r"path\.n_waypoints"):
        load_train_config(TINY | {"path": {"n_waypoints": 0}})


def test_act_before_reset_says_so(tiny_run):
    pol = ACOPPOPolicy(checkpoint=tiny_run / "final_model.zip")
    env = acodwa_env.parallel_env(ENV)
    obs, _ = env.reset(seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        pol.act(obs["robot_0"])


def test_shipped_train_config_builds_its_stages():
    from agents.train import env_config, stages

    cfg = load_train_config("configs/train/aco_ppo.yaml")
    assert cfg.agent == "aco_ppo" and cfg.path.planner == "aco_dwa"
    for _, overrides in stages(cfg):
        env = env_config(cfg, overrides)
        assert env.observation == "dict" and env.rewards.progress == 0.0
        assert env.tasks.mode == "handling" and 4 <= env.n_robots <= 8


def test_shipped_checkpoint_runs_as_the_planner_name_aco_ppo():
    from baselines.registry import make_policy

    pol = make_policy("aco_ppo", **{"checkpoint.params": {"planner_overrides": FAST}})
    assert isinstance(pol, ACOPPOPolicy) and pol.meta["layout"] == "paper_30x30"
    env = acodwa_env.parallel_env("configs/env/paper_multi.yaml", n_robots=1, max_cycles=5)
    obs, _ = env.reset(seed=0)
    pol.reset(env.episode_context("robot_0"), seed=0)
    for _ in range(3):
        a = pol.act(obs["robot_0"])
        assert a.shape == (2,) and np.all(np.abs(a) <= 1)
        obs, *_ = env.step({"robot_0": a})


def test_residual_env_executes_the_tracker_command_plus_the_action(monkeypatch):
    """With residual=True the env adds the actor's output to the tracker's command, clipped."""
    from agents.residual import N_BASE_FEATURES

    penv = PathFollowEnv(ENV | {"max_cycles": 200}, planner_overrides=FAST, residual=True)
    obs, _ = penv.reset(seed=2)
    assert obs["robot_0"].shape == (32 + 8 + n_features(5) + N_BASE_FEATURES,)
    assert n_features(5, residual=True) == n_features(5) + N_BASE_FEATURES
    sent: list[dict[str, np.ndarray]] = []
    step = penv.env.step

    def record(actions):
        sent.append({a: np.array(v) for a, v in actions.items()})
        return step(actions)

    monkeypatch.setattr(penv.env, "step", record)
    assert penv.bases is not None
    nudge = np.array([-0.3, 0.8], np.float32)
    for k in range(120):
        bases = {a: penv.bases[a].last.copy() for a in penv.agents}
        for a in penv.agents:  # the observation ends with the base command
            np.testing.assert_array_equal(obs[a][-N_BASE_FEATURES:], bases[a])
        act = nudge if k == 0 else np.zeros(2, np.float32)
        obs, _, _, _, infos = penv.step(dict.fromkeys(penv.agents, act))
        for a, v in sent[-1].items():
            np.testing.assert_allclose(v, np.clip(bases[a] + act, -1, 1), atol=1e-7)
    # the zero action is the tracker along the plan: the robots make progress along it
    progress = sum(f.progress for f in penv.followers.values())
    assert progress > 3.0 or any(i.get("tasks_completed", 0) for i in infos.values())


def test_residual_checkpoint_acts_as_base_plus_actor(tmp_path, monkeypatch):
    import agents.ppo

    out = tmp_path / "res"
    cfg = TINY | {"output": str(out), "path": TINY["path"] | {"residual": True}}
    train(load_train_config(cfg))
    ckpt = out / "final_model.zip"
    pol = ACOPPOPolicy(checkpoint=ckpt, planner_overrides=FAST)
    assert pol.meta["path"]["residual"] and pol.base is not None
    assert pol.meta["obs_dim"] == 32 + 8 + n_features(4, residual=True)
    env, obs = _context(seed=4)
    pol.reset(env.episode_context("robot_0"), seed=0)
    monkeypatch.setattr(agents.ppo, "predict", lambda *a, **k: np.zeros(2, np.float32))
    a = pol.act(obs["robot_0"])
    np.testing.assert_array_equal(a, pol.base.last)  # a zero actor output drives the tracker
    # metadata that claims no residual no longer adds up to the network input
    bad = _with_metadata(ckpt, tmp_path / "bad.zip", lambda m: m["path"].update(residual=False))
    with pytest.raises(CheckpointError, match="obs_dim"):
        ACOPPOPolicy(checkpoint=bad, planner_overrides=FAST)


def test_handover_needs_a_residual_checkpoint_and_the_shield_filters(tiny_run):
    ckpt = tiny_run / "final_model.zip"
    with pytest.raises(ConfigError, match=r"handover=2\.0 needs a residual"):
        ACOPPOPolicy(checkpoint=ckpt, planner_overrides=FAST, handover=2.0)
    pol = ACOPPOPolicy(checkpoint=ckpt, planner_overrides=FAST, shield="aco_dwa")
    env, obs = _context(seed=4)
    pol.reset(env.episode_context("robot_0"), seed=0)
    for _ in range(5):
        a = pol.act(obs["robot_0"])
        assert a.shape == (2,) and np.all(np.abs(a) <= 1)
        obs, *_ = env.step({ag: a if ag == "robot_0" else np.zeros(2, np.float32) for ag in obs})
    assert pol.shield is not None and pol.shield.stats.decisions == 5
    stats = pol.stats()
    assert (stats["shield_slowed"], stats["shield_stopped"]) == (
        pol.shield.stats.slowed,
        pol.shield.stats.stopped,
    )
    assert "handovers" not in stats  # no handover asked for
