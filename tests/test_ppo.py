"""PPO learner: tiny train -> save -> load -> evaluate, resume, config and checkpoint errors."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("supersuit")

import acodwa_env
from acodwa_env.env.observations import ObservationFlattener
from acodwa_env.errors import CheckpointError, ConfigError
from agents.config import load_train_config
from agents.ppo import PPODWAPolicy, PPOPolicy
from agents.train import main, train
from agents.weights_env import DWAWeightsEnv, softmax_weights

TINY = {
    "name": "tiny",
    "env": "configs/env/small_open.yaml",
    "env_overrides": {"max_cycles": 30},
    "total_timesteps": 512,
    "n_envs": 2,
    "num_cpus": 2,
    "checkpoint_every": 256,
    "progress_bar": False,
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1},
    "eval": {"every": 256, "n_episodes": 2},
}
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(autouse=True)
def _cwd(monkeypatch):
    monkeypatch.chdir(ROOT)  # configs/env paths are relative to the repository root


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ppo") / "run"
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        train(load_train_config(TINY | {"output": str(out)}))
    return out


def test_tiny_train_writes_checkpoints_logs_and_curve(tiny_run):
    assert (tiny_run / "final_model.zip").is_file()
    assert (tiny_run / "best_model.zip").is_file()
    assert sorted(p.name for p in (tiny_run / "checkpoints").glob("*.zip"))
    assert (tiny_run / "logs" / "session_0" / "progress.csv").is_file()
    assert list((tiny_run / "logs" / "session_0").glob("events.out.tfevents*"))
    rows = (tiny_run / "eval.csv").read_text().splitlines()
    assert rows[0].startswith("timesteps,wall_s,episodes,success_rate")
    assert len(rows) >= 3
    state = json.loads((tiny_run / "state.json").read_text())
    assert state["timesteps"] >= 512


def test_checkpoint_evaluates_through_the_runner(tiny_run):
    from baselines.evaluation import EpisodeTask, PolicySpec, run_episode

    ckpt = str(tiny_run / "final_model.zip")
    env = {"layout": "open_10x10", "n_robots": 2, "max_cycles": 30, "tasks": {"min_distance": 3}}
    for seed in (0, 1):
        res = run_episode(EpisodeTask("tiny", env, PolicySpec(spec=f"ppo:{ckpt}"), seed))
        assert res.error is None, res.error
        assert len(res.rows) == 2
        assert all(r["status"] == "ok" and "collisions_total" in r for r in res.rows)
    # deterministic: the same seed gives the same rows
    a = run_episode(EpisodeTask("tiny", env, PolicySpec(spec=f"ppo:{ckpt}"), 3)).rows
    b = run_episode(EpisodeTask("tiny", env, PolicySpec(spec=f"ppo:{ckpt}"), 3)).rows
    assert [r["path_length"] for r in a] == [r["path_length"] for r in b]


def test_flattener_reproduces_the_env_flat_observation():
    flat_env = acodwa_env.parallel_env("configs/env/small_open.yaml", observation="flat")
    dict_env = acodwa_env.parallel_env("configs/env/small_open.yaml", observation="dict")
    fo, _ = flat_env.reset(seed=5)
    do, _ = dict_env.reset(seed=5)
    flat = ObservationFlattener(dict_env.episode_context("robot_0"))
    rng = np.random.default_rng(0)
    for _ in range(20):
        for a in dict_env.agents:
            np.testing.assert_allclose(flat(do[a]), fo[a], atol=2e-5)
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in dict_env.agents}
        fo, *_ = flat_env.step(acts)
        do, *_ = dict_env.step(acts)


def test_resume_continues_the_timestep_count(tiny_run, tmp_path):
    import shutil

    run = tmp_path / "resume"
    shutil.copytree(tiny_run, run)
    before = json.loads((run / "state.json").read_text())["timesteps"]
    cfg = load_train_config(TINY | {"output": str(run), "total_timesteps": before + 256})
    train(cfg, resume=True)
    after = json.loads((run / "state.json").read_text())["timesteps"]
    assert after >= before + 256
    assert after < 2 * before + 256  # continued, not restarted from zero
    assert (run / "logs" / "session_1").is_dir()
    with pytest.raises(ConfigError, match="--resume"):
        train(load_train_config(TINY | {"output": str(run)}))


def test_bad_config_key_names_the_key(tmp_path):
    with pytest.raises(ConfigError, match=r"ppo\.learning_rat"):
        load_train_config(TINY | {"ppo": {"learning_rat": 1e-3}})
    with pytest.raises(ConfigError, match="n_envs"):
        load_train_config(TINY | {"n_envs": 0})
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nppo: {n_step: 3}\n")
    assert main([str(bad)]) == 2
    assert main(["configs/train/small.yaml", "eval.evry=3"]) == 2


def test_missing_and_corrupted_checkpoints(tmp_path, tiny_run):
    with pytest.raises(CheckpointError, match="does not exist"):
        PPOPolicy(checkpoint=tmp_path / "nope.zip")
    junk = tmp_path / "junk.zip"
    junk.write_bytes(b"not a zip at all")
    with pytest.raises(CheckpointError, match="corrupted"):
        PPOPolicy(checkpoint=junk)
    # a zip whose members were truncated
    cut = tmp_path / "cut.zip"
    data = (tiny_run / "final_model.zip").read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError):
        PPOPolicy(checkpoint=cut)
    with pytest.raises(CheckpointError, match="not 'ppo_dwa'"):
        PPODWAPolicy(checkpoint=tiny_run / "final_model.zip")


def test_plain_sb3_zip_without_metadata_is_rejected(tmp_path, tiny_run):
    src = tiny_run / "final_model.zip"
    dst = tmp_path / "plain.zip"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            body = zin.read(item.filename)
            if item.filename == "data":
                d = json.loads(body)
                d.pop("acodwa", None)
                body = json.dumps(d).encode()
            zout.writestr(item, body)
    with pytest.raises(CheckpointError, match="no acodwa metadata"):
        PPOPolicy(checkpoint=dst)


def test_wrong_observation_space_and_env_version(tiny_run, monkeypatch):
    pol = PPOPolicy(checkpoint=tiny_run / "final_model.zip")
    env = acodwa_env.parallel_env("configs/env/small_open.yaml", overrides=["lidar.n_rays=16"])
    env.reset(seed=0)
    with pytest.raises(CheckpointError, match=r"lidar\.n_rays: checkpoint 32, env 16"):
        pol.reset(env.episode_context("robot_0"), seed=0)
    import agents.ppo

    monkeypatch.setattr(agents.ppo.acodwa_env, "__version__", "9.9.9")
    with pytest.raises(CheckpointError, match=r"9\.9\.9"):
        PPOPolicy(checkpoint=tiny_run / "final_model.zip")


def test_softmax_weights_zero_action_is_the_prior():
    w = softmax_weights(np.zeros(3), 0.5, (0.45, 0.30, 0.25))
    np.testing.assert_allclose(w, [0.45, 0.30, 0.25])
    w = softmax_weights(np.array([1.0, -1.0, -1.0]), 0.5)
    assert w[0] > 0.45 and abs(w.sum() - 1) < 1e-12


def test_ppo_dwa_tiny_train_and_policy(tmp_path):
    over = {"global_planner.params.n_iterations": 20, "global_planner.params.n_ants": 10}
    env = DWAWeightsEnv(
        {"layout": "open_10x10", "n_robots": 2, "max_cycles": 10}, planner_overrides=over
    )
    obs, _ = env.reset(seed=0)
    assert obs["robot_0"].shape == env.observation_space("robot_0").shape
    obs, _, _, _, infos = env.step({a: np.zeros(3, np.float32) for a in env.agents})
    np.testing.assert_allclose(infos["robot_0"]["dwa_weights"], [0.45, 0.30, 0.25])
    cfg = load_train_config(
        TINY
        | {
            "agent": "ppo_dwa",
            "output": str(tmp_path / "dwa"),
            "env_overrides": {"max_cycles": 16},
            "total_timesteps": 64,
            "num_cpus": 0,
            "n_envs": 1,
            "checkpoint_every": 64,
            "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1},
            "eval": {"every": 10_000, "n_episodes": 1},
            "dwa": {"planner_overrides": over},
        }
    )
    out = train(cfg)
    pol = PPODWAPolicy(checkpoint=out / "final_model.zip")
    denv = acodwa_env.parallel_env("configs/env/small_open.yaml", max_cycles=10)
    o, _ = denv.reset(seed=1)
    pol.reset(denv.episode_context("robot_0"), seed=1)
    a = pol.act(o["robot_0"])
    assert a.shape == (2,) and np.all(np.abs(a) <= 1)
    assert "mean_dwa_weights" in pol.stats()
    with pytest.raises(CheckpointError, match="ppo_dwa"):
        PPOPolicy(checkpoint=out / "final_model.zip")


@pytest.mark.slow
def test_rllib_tiny_run():
    """Only where ray[rllib]==2.60.0 is installed (its own venv, see docs/rl.md)."""
    ray = pytest.importorskip("ray")
    pytest.importorskip("ray.rllib")
    from agents.rllib import build_algorithm

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        algo = build_algorithm(
            {"layout": "open_10x10", "n_robots": 2, "max_cycles": 30},
            train_batch_size=200,
            minibatch_size=100,
            num_epochs=1,
        )
        res = algo.train()
        assert res["num_env_steps_sampled_lifetime"] >= 200
        algo.stop()
    finally:
        ray.shutdown()


def test_curriculum_stages_are_cut_at_the_budget():
    from agents.train import stages

    cfg = load_train_config(
        TINY
        | {
            "total_timesteps": 300,
            "curriculum": [
                {"until_timesteps": 100, "env_overrides": {"max_cycles": 10}},
                {"until_timesteps": 500, "env_overrides": {"max_cycles": 20}},
            ],
        }
    )
    assert stages(cfg) == [(100, {"max_cycles": 10}), (300, {"max_cycles": 20})]
    with pytest.raises(ConfigError, match="must increase"):
        load_train_config(TINY | {"curriculum": [{"until_timesteps": 5}, {"until_timesteps": 5}]})


# ----------------------------------------------------------------------------- resume edges
def _copy_run(tiny_run: Path, tmp_path: Path) -> Path:
    import shutil

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    return run


def _config_file(tmp_path: Path, data: dict) -> str:
    import yaml

    path = tmp_path / "train.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def _curve_steps(run: Path) -> list[int]:
    import csv

    with (run / "eval.csv").open() as fh:
        return [int(r["timesteps"]) for r in csv.DictReader(fh)]


def test_resume_of_a_finished_run_says_so_and_exits_cleanly(tiny_run, tmp_path, capsys):
    """It crashed: AttributeError 'CheckpointAndEvalCallback' object has no attribute 'model'."""
    run = _copy_run(tiny_run, tmp_path)
    before = {p: p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()}
    cfg = load_train_config(TINY | {"output": str(run)})
    assert train(cfg, resume=True) == run
    assert "is finished: trained to 512 steps" in capsys.readouterr().out
    assert {p: p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()} == before
    assert main([_config_file(tmp_path, TINY | {"output": str(run)}), "--resume"]) == 0
    assert "nothing to do (raise total_timesteps to extend it)" in capsys.readouterr().out


def test_resume_with_changed_ppo_hyperparameters_is_refused(tiny_run, tmp_path, capsys):
    """New PPO values were silently ignored while config.yaml recorded them."""
    run = _copy_run(tiny_run, tmp_path)
    saved = (run / "config.yaml").read_text()
    changed = TINY | {"output": str(run), "total_timesteps": 768}
    changed = changed | {"ppo": TINY["ppo"] | {"learning_rate": 1e-4, "n_epochs": 2}}
    with pytest.raises(ConfigError, match=r"ppo\.learning_rate: 0\.0003 -> 0\.0001; ppo\.n_epochs"):
        train(load_train_config(changed), resume=True)
    with pytest.raises(ConfigError, match=r"n_envs cannot change"):  # even when allowed
        train(load_train_config(changed | {"n_envs": 3}), resume=True, allow_ppo=True)
    assert (run / "config.yaml").read_text() == saved  # nothing recorded
    assert main([_config_file(tmp_path, changed), "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pass --allow-changed-ppo" in err[0]


def test_allowed_ppo_changes_reach_the_loaded_model(tiny_run):
    """--allow-changed-ppo passes the new values to PPO.load, which rebuilds the schedules."""
    from stable_baselines3 import PPO

    from agents.resume import check_resume_changes

    saved = load_train_config(tiny_run / "config.yaml").model_dump()
    new = load_train_config(TINY | {"ppo": TINY["ppo"] | {"learning_rate": 1e-4}}).model_dump()
    new["output"] = saved["output"]
    changes = check_resume_changes(saved, new, allow_ppo=True)
    assert changes == {"learning_rate": 1e-4}
    model = PPO.load(str(tiny_run / "final_model.zip"), device="cpu", **changes)
    assert model.learning_rate == 1e-4 and model.lr_schedule(0.5) == pytest.approx(1e-4)


def test_resume_skips_a_truncated_checkpoint_and_never_repeats_a_timestep(tiny_run, tmp_path):
    """A cut last checkpoint gave a raw "wasn't a zip-file"; the curve repeated a timestep."""
    run = _copy_run(tiny_run, tmp_path)
    last = run / json.loads((run / "state.json").read_text())["last_checkpoint"]
    last.write_bytes(last.read_bytes()[: last.stat().st_size // 2])
    assert _curve_steps(run) == [256, 512]  # the 512 row belongs to the lost checkpoint
    cfg = load_train_config(TINY | {"output": str(run), "total_timesteps": 768})
    with pytest.warns(UserWarning, match=r"ckpt_000000512\.zip cannot be loaded"):
        train(cfg, resume=True)
    steps = _curve_steps(run)
    assert steps == sorted(set(steps)) and steps[0] == 256 and steps[-1] >= 768, steps
    assert json.loads((run / "state.json").read_text())["timesteps"] >= 768


@pytest.mark.parametrize(
    "damage", ["{", "[]", '{"timesteps": "many"}', '{"last_checkpoint": 3}', b"\xff\xfe"]
)
def test_damaged_state_json_is_a_checkpoint_error(tiny_run, tmp_path, capsys, damage):
    run = _copy_run(tiny_run, tmp_path)
    state = run / "state.json"
    state.write_bytes(damage if isinstance(damage, bytes) else damage.encode())
    with pytest.raises(CheckpointError, match=r"state\.json is damaged"):
        train(load_train_config(TINY | {"output": str(run)}), resume=True)
    assert main([_config_file(tmp_path, TINY | {"output": str(run)}), "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "state.json is damaged" in err[0]


def test_no_intact_checkpoint_is_a_checkpoint_error(tiny_run, tmp_path):
    run = _copy_run(tiny_run, tmp_path)
    for p in (run / "checkpoints").glob("*.zip"):
        p.write_bytes(b"PK\x03\x04 cut")
    cfg = load_train_config(TINY | {"output": str(run), "total_timesteps": 768})
    with pytest.warns(UserWarning), pytest.raises(CheckpointError, match="no checkpoint in"):
        train(cfg, resume=True)


def test_resume_with_allowed_ppo_changes_trains_with_them(tiny_run, tmp_path):
    from stable_baselines3 import PPO

    run = _copy_run(tiny_run, tmp_path)
    changed = TINY | {"output": str(run), "total_timesteps": 768}
    changed = changed | {"ppo": TINY["ppo"] | {"learning_rate": 1e-4}}
    train(load_train_config(changed), resume=True, allow_ppo=True)
    assert PPO.load(str(run / "final_model.zip"), device="cpu").learning_rate == 1e-4
    assert "learning_rate: 0.0001" in (run / "config.yaml").read_text()


def test_training_evaluation_measures_arrivals_with_the_metric_functions():
    """The periodic evaluation of training runs: path length and turns of arrived robots."""
    from agents.callbacks import evaluate_episodes
    from baselines.registry import make_policy

    cfg = {"layout": "open_10x10", "n_robots": 1, "max_cycles": 150,
           "tasks": {"starts": [(2.5, 5.5, 0.0)], "goals": [(7.5, 5.5)]}}  # fmt: skip
    out = evaluate_episodes(lambda: make_policy("astar_dwa"), cfg, [0])
    assert out["success_rate"] == 1.0
    assert 4.5 < out["path_length"] < 6.5  # 5 m apart, goal tolerance 0.3 m
    assert out["turns"] >= 0


@pytest.mark.parametrize("name", ["ppo_small.zip", "ppo_dwa.zip", "aco_ppo.zip"])
def test_fast_predict_equals_sb3_predict_bit_for_bit(name):
    """agents.ppo.predict skips SB3's per-call overhead, not its arithmetic."""
    from agents.ppo import load_model, predict

    kind = {"ppo_small.zip": "ppo", "ppo_dwa.zip": "ppo_dwa", "aco_ppo.zip": "aco_ppo"}[name]
    model = load_model(Path("agents/checkpoints") / name, kind=kind)
    rng = np.random.default_rng(0)
    shape = model.observation_space.shape
    for scale in (0.1, 1.0, 10.0):  # large inputs: actions clipped to the space
        for _ in range(20):
            obs = (scale * rng.normal(size=shape)).astype(np.float32)
            ref, _ = model.predict(obs, deterministic=True)
            assert np.array_equal(predict(model, obs), ref)
    batch = rng.normal(size=(3, *shape)).astype(np.float32)  # not one observation: SB3's path
    assert np.array_equal(predict(model, batch), model.predict(batch, deterministic=True)[0])
