"""The BenchMARL task: specs, a few MAPPO iterations from Python, IPPO from the Hydra CLI."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from acodwa_env.errors import ConfigError

pytest.importorskip(
    "benchmarl", reason="BenchMARL is not installed (pip install -e '.[benchmarl]'), see docs/rl.md"
)
from torchrl.envs.utils import check_env_specs

from agents.benchmarl.task import WarehouseTask

ROOT = Path(__file__).resolve().parents[1]


def test_task_builds_the_unmodified_env_with_valid_specs():
    task = WarehouseTask.WAREHOUSE.get_from_yaml()
    env = task.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cpu")()
    check_env_specs(env)
    assert task.max_steps(env) == 200
    assert task.group_map(env) == {"robot": [f"robot_{i}" for i in range(4)]}
    assert set(task.observation_spec(env)["robot"].keys()) == {"observation"}
    assert task.state_spec(env)["state"].shape == env.state_space.shape


def test_task_config_errors_name_the_key():
    task = WarehouseTask.WAREHOUSE.get_task({"n_robots": 4, "observation": "dict"})
    with pytest.raises(ConfigError, match="observation=flat"):
        task.get_env_fun(1, True, 0, "cpu")
    task = WarehouseTask.WAREHOUSE.get_task({"n_robot": 4})
    with pytest.raises(ConfigError, match="n_robot"):
        task.max_steps(None)


@pytest.mark.slow  # 30-45 s on 2 cores
def test_mappo_runs_a_few_iterations(tmp_path):
    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    task = WarehouseTask.WAREHOUSE.get_from_yaml()
    task.config.update(max_cycles=40)
    cfg = ExperimentConfig.get_from_yaml()
    cfg.loggers, cfg.render, cfg.checkpoint_at_end = ["csv"], False, False
    cfg.max_n_iters = 3
    cfg.on_policy_collected_frames_per_batch = 160
    cfg.on_policy_n_envs_per_worker = 2
    cfg.on_policy_minibatch_size = 80
    cfg.on_policy_n_minibatch_iters = 2
    cfg.evaluation_interval, cfg.evaluation_episodes = 320, 1
    cfg.save_folder = str(tmp_path)
    exp = Experiment(
        task=task, algorithm_config=MappoConfig.get_from_yaml(), seed=0, config=cfg,
        model_config=MlpConfig.get_from_yaml(), critic_model_config=MlpConfig.get_from_yaml(),
    )  # fmt: skip
    exp.run()
    assert exp.n_iters_performed == 3 and exp.total_frames == 480
    assert list(tmp_path.rglob("collection_reward_episode_reward_mean.csv"))


@pytest.mark.slow  # about 30 s on 2 cores (mostly imports)
def test_ippo_runs_from_the_hydra_cli(tmp_path):
    cmd = [
        sys.executable, "-m", "agents.benchmarl.run", "algorithm=ippo", "task.max_cycles=30",
        "experiment.max_n_iters=1", "experiment.on_policy_collected_frames_per_batch=60",
        "experiment.on_policy_minibatch_size=30", "experiment.on_policy_n_minibatch_iters=1",
        "experiment.evaluation=false", f"hydra.run.dir={tmp_path}",
    ]  # fmt: skip
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert list(tmp_path.rglob("collection_reward_episode_reward_mean.csv"))
