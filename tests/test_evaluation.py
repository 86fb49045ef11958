"""The evaluation runner, run folders, resume, reports and the CLI on a tiny real scenario."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from acodwa_env.errors import CheckpointError, ConfigError
from acodwa_env.policy import RandomPolicy
from baselines.evaluate import main
from baselines.evaluation import (
    EpisodeTask,
    EvaluationError,
    PolicySpec,
    ResultsCorruptError,
    load_experiment,
    run_episode,
    run_experiment,
)
from baselines.evaluation.recorder import read_csv_rows
from baselines.evaluation.report import SUMMARY_METRICS, canonical_rows

RANDOM = "acodwa_env.policy:RandomPolicy"
TINY_ENV = {"layout": "open_10x10", "n_robots": 2, "max_cycles": 40}


class TracingPolicy(RandomPolicy):
    """Random actions plus the optional stats() and overlay() of the Policy contract."""

    def reset(self, context, *, seed=None):
        super().reset(context, seed=seed)
        self.n = 0
        self.context = context

    def act(self, observation):
        self.n += 1
        return super().act(observation)

    def stats(self):
        return {
            "cells": [(1, 0), (2, 0), (3, 1)],
            "length": 1 + math.sqrt(2),
            "trace": [5.0, 4.0, 4.0, 3.0] + [3.0] * 60,
            "mean_trace": [6.0] * 64,
            "wall_time": 0.01,
            "step_times": [1e-3] * self.n,
        }

    def overlay(self):
        return {"polylines": [(np.array([[0.5, 0.5], [1.5, 1.5]]), (255, 0, 0))], "markers": []}


class CrashingPolicy(RandomPolicy):
    def act(self, observation):
        raise RuntimeError("boom inside act")


def experiment(tmp_path: Path, **extra):
    data = {
        "name": "tiny",
        "scenarios": {
            "open": {"env": TINY_ENV},
            "open1": {"env": TINY_ENV, "overrides": {"n_robots": 1}},
        },
        "policies": [
            {"spec": RANDOM, "label": "aco_dwa"},
            {"spec": "test_evaluation:TracingPolicy", "label": "aco"},
        ],
        "seeds": {"count": 3},
        "output": str(tmp_path / "run"),
        "plots": False,
    }
    data |= extra
    return load_experiment(data)[0]


def canon(folder: Path):
    return canonical_rows(read_csv_rows(folder / "results.csv"))


def test_run_episode_records_rows_per_robot():
    task = EpisodeTask(
        "open", TINY_ENV, PolicySpec(spec="test_evaluation:TracingPolicy"), 7, keep_poses=True
    )
    res = run_episode(task)
    assert res.error is None
    assert [r["robot"] for r in res.rows] == ["robot_0", "robot_1"]
    for r in res.rows:
        assert r["status"] == "ok"
        assert r["path_length_total"] > 0
        assert r["t_max"] == pytest.approx(4.0)
        assert r["censored"] == (not r["success"])
        assert r["convergence_iter"] == 4 and r["stagnation_iter"] == 4 and r["plan_turns"] == 1
        assert r["step_time_mean_ms"] == pytest.approx(1.0)
    poses = res.arrays["robot_0/poses"]
    assert poses.shape[1] == 3 and len(poses) >= 2
    assert "grid_occupied" in res.arrays and "robot_1/trace" in res.arrays
    # deterministic: the same task gives the same rows
    again = run_episode(task)
    assert [r["path_length"] for r in again.rows] == [r["path_length"] for r in res.rows]


def test_rendered_episode_gets_frames_with_overlays():
    task = EpisodeTask(
        "open", TINY_ENV | {"max_cycles": 5}, PolicySpec(spec="test_evaluation:TracingPolicy"), 0
    )
    res = run_episode(task, render=True)
    assert res.error is None
    assert len(res.frames) >= 2 and res.frames[0].ndim == 3


def test_crash_becomes_failure_rows_and_the_sweep_goes_on(tmp_path):
    exp = experiment(
        tmp_path,
        policies=[
            {"spec": "test_evaluation:CrashingPolicy", "label": "bad"},
            {"spec": RANDOM, "label": "aco_dwa"},
        ],
    )
    out = run_experiment(exp, progress=False)
    assert out.episodes_run == 12
    rows = read_csv_rows(tmp_path / "run" / "results.csv")
    bad = [r for r in rows if r["policy"] == "bad"]
    assert bad and all(r["status"] == "error" and r["success"] == "0" for r in bad)
    assert "boom inside act" in bad[0]["error"]
    assert all(r["status"] == "ok" for r in rows if r["policy"] == "aco_dwa")
    assert out.summary["table"]["open"]["bad"]["errors"] == 3


def test_summary_numbers_are_recomputed_from_the_csv(tmp_path):
    exp = experiment(tmp_path, seeds=[3, 4, 5, 6])
    out = run_experiment(exp, progress=False)
    folder = tmp_path / "run"
    rows = read_csv_rows(folder / "results.csv")
    summary = json.loads((folder / "summary.json").read_text())
    assert summary == json.loads(json.dumps(out.summary))
    for name, col, only_success, _ in SUMMARY_METRICS:
        for sc in ("open", "open1"):
            for pol in ("aco_dwa", "aco"):
                per_seed = []
                for seed in (3, 4, 5, 6):
                    vals = [
                        float(r[col]) for r in rows
                        if (r["scenario"], r["policy"], int(r["seed"])) == (sc, pol, seed)
                        and r[col] != "" and (not only_success or r["success"] == "1")
                    ]  # fmt: skip
                    if vals:
                        per_seed.append(sum(vals) / len(vals))
                got = summary["table"][sc][pol][name]
                assert got["n"] == len(per_seed)
                if per_seed:
                    assert got["mean"] == pytest.approx(np.mean(per_seed))
    # paired differences: aco - aco_dwa on the same seeds
    d = summary["paired"]["open"]["aco"]["path_length"]
    a = summary["table"]["open"]["aco"]["path_length"]["mean"]
    b = summary["table"]["open"]["aco_dwa"]["path_length"]["mean"]
    if d["n"] == 4:
        assert d["mean"] == pytest.approx(a - b)
    md = (folder / "summary.md").read_text()
    mean = summary["table"]["open"]["aco_dwa"]["time_to_goal"]["mean"]
    assert f"{mean:.3g}" in md and "Paired differences against aco_dwa" in md


def test_kill_and_resume_gives_the_uninterrupted_csv(tmp_path):
    full = experiment(tmp_path, output=str(tmp_path / "full"))
    run_experiment(full, progress=False, report=False)
    reference = canon(tmp_path / "full")
    assert len(reference) == 2 * 3 * 3  # (2 + 1 robots) x 2 policies x 3 seeds

    exp = experiment(tmp_path)
    first = run_experiment(exp, progress=False, report=False, limit=4)  # "killed" after 4 episodes
    assert first.episodes_run == 4
    with pytest.raises(EvaluationError, match="--resume"):
        run_experiment(exp, progress=False, report=False)
    second = run_experiment(exp, progress=False, report=False, resume=True)
    assert (second.episodes_run, second.episodes_skipped) == (8, 4)
    assert canon(tmp_path / "run") == reference

    # a kill in the middle of a write: the last line is cut off
    csv_path = tmp_path / "run" / "results.csv"
    data = csv_path.read_bytes()
    csv_path.write_bytes(data[:-25])
    with pytest.raises(ResultsCorruptError, match=r"truncated|bytes after|checksum"):
        run_experiment(exp, progress=False, report=False, resume=True)
    healed = run_experiment(exp, progress=False, report=False, resume=True, repair=True)
    assert healed.episodes_run == 1
    assert canon(tmp_path / "run") == reference

    # an edited row fails its checksum
    text = csv_path.read_text().splitlines(keepends=True)
    text[2] = text[2].replace("robot_", "robot_9", 1)
    csv_path.write_text("".join(text))
    with pytest.raises(ResultsCorruptError, match="checksum"):
        run_experiment(exp, progress=False, report=False, resume=True)


def test_workers_one_and_two_give_identical_results(tmp_path):
    one = experiment(tmp_path, output=str(tmp_path / "w1"))
    two = experiment(tmp_path, output=str(tmp_path / "w2"))
    run_experiment(one, workers=1, progress=False, report=False)
    run_experiment(two, workers=2, progress=False, report=False)
    assert canon(tmp_path / "w1") == canon(tmp_path / "w2")


def test_bad_inputs_fail_before_any_episode(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_experiment(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenarios: {a: {env: {}}}\npolicies: [random]\nseeds: [0]\nsedes: 3\n")
    with pytest.raises(ConfigError, match="sedes"):
        load_experiment(bad)
    bad.write_text("scenarios: {a: {env: {}}}\npolicies: [random]\nseeds: {count: 0}\n")
    with pytest.raises(ConfigError, match="seeds"):
        load_experiment(bad)
    with pytest.raises(ConfigError, match=r"scenarios\.open"):
        run_experiment(
            experiment(tmp_path, scenarios={"open": {"env": TINY_ENV, "overrides": {"n_robot": 2}}})
        )
    with pytest.raises(ConfigError, match="no_such_policy"):
        run_experiment(experiment(tmp_path, policies=["no_such_policy"]))
    with pytest.raises(ConfigError, match="not_a_module"):
        run_experiment(experiment(tmp_path, policies=["not_a_module:Policy"]))
    with pytest.raises(CheckpointError, match="missing or unreadable"):
        run_experiment(experiment(tmp_path, policies=[f"ppo:{tmp_path / 'nope.zip'}"]))
    assert not (tmp_path / "run").exists()

    run_experiment(experiment(tmp_path, seeds=[0]), progress=False, report=False)
    changed = experiment(tmp_path, scenarios={"open": {"env": TINY_ENV | {"max_cycles": 41}}})
    before = (tmp_path / "run" / "results.csv").read_bytes()
    with pytest.raises(EvaluationError, match=r"different config \(changed: scenarios.open\)"):
        run_experiment(changed, resume=True, progress=False)
    assert (tmp_path / "run" / "results.csv").read_bytes() == before
    out = run_experiment(changed, overwrite=True, progress=False, report=False)
    assert out.episodes_run == 1 * 2 * 3


@pytest.mark.skipif(importlib.util.find_spec("ray") is not None, reason="ray is installed")
def test_ray_backend_without_ray_is_a_clear_error(tmp_path):
    with pytest.raises(EvaluationError, match="acodwa_env\\[ray\\]"):
        run_experiment(experiment(tmp_path, seeds=[0]), backend="ray", progress=False)


def test_cli_runs_an_experiment_file_with_plots_and_video(tmp_path, capsys):
    yaml_path = tmp_path / "exp.yaml"
    yaml_path.write_text(
        "name: cli\n"
        "scenarios:\n  open: {env: {layout: open_10x10, n_robots: 2, max_cycles: 20}}\n"
        f"policies: [{{spec: '{RANDOM}', label: aco_dwa}},\n"
        "  {spec: 'test_evaluation:TracingPolicy', label: ga}]\n"
        "seeds: {count: 2}\n"
        f"output: {tmp_path / 'out'}\n"
        "video: {max_frames: 5}\n"
    )
    assert main([str(yaml_path), "--no-progress"]) == 0
    folder = tmp_path / "out"
    for name in ("results.csv", "metadata.json", "summary.md", "summary.json"):
        assert (folder / name).is_file()
    meta = json.loads((folder / "metadata.json").read_text())
    assert meta["config"]["name"] == "cli" and meta["machine"]["cpu_count"] >= 1
    assert meta["versions"]["numpy"] and meta["runs"][0]["episodes_run"] == 4
    assert (folder / "plots" / "trajectories_open.png").is_file()
    assert (folder / "plots" / "convergence_open.png").is_file()
    assert (folder / "plots" / "bar_success.png").is_file()
    assert list((folder / "video").glob("*.gif"))
    # overrides: more seeds with --resume run only the new ones
    assert main([str(yaml_path), "--no-progress", "--resume", "--seeds", "3", "--no-plots"]) == 0
    assert "2 episodes run, 4 already done" in capsys.readouterr().out
    # an error is a message and exit status 2, not a traceback
    assert main([str(yaml_path), "--no-progress", "--policies", "ppo:/no/such/ckpt.zip"]) == 2
    assert "missing or unreadable" in capsys.readouterr().err
    assert main([str(yaml_path), "--scenarios", "nope"]) == 2


def test_registry_policies_report_plan_and_step_statistics():
    env = {"layout": "small_warehouse_12x12", "n_robots": 1, "max_cycles": 60}
    params = {"global_planner.params.n_iterations": 40}
    task = EpisodeTask("small", env, PolicySpec(spec="aco", params=params), 0, keep_poses=True)
    res = run_episode(task)
    assert res.error is None, res.error
    row = res.rows[0]
    assert row["plan_cells"] >= 2 and row["plan_length"] > 0 and row["plan_turns"] >= 0
    assert 1 <= row["convergence_iter"] <= 40 and row["plan_iterations"] == 40
    assert row["plan_time_ms"] > 0 and row["step_time_p95_ms"] >= 0
    assert res.arrays["robot_0/trace"].size == 40 and res.arrays["robot_0/points"].shape[1] == 2


def test_policies_warm_up_once_per_process_outside_timed_episodes(tmp_path, monkeypatch):
    from baselines.evaluation import runner

    monkeypatch.setattr(runner, "_WARMED", {})
    task = EpisodeTask("open", TINY_ENV, PolicySpec(spec="test_evaluation:TracingPolicy"), 7)
    first = run_episode(task)
    second = run_episode(task)
    assert first.warm_up_s > 0.0 and second.warm_up_s == 0.0
    assert all(r["episode_wall_s"] > 0 for r in first.rows)
    monkeypatch.setattr(runner, "_WARMED", {})
    run_experiment(experiment(tmp_path), progress=False, report=False)
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text())
    assert set(meta["runs"][-1]["warm_up_s"]) == {"aco_dwa", "aco"}


def test_warm_ups_take_turns_on_the_compile_lock(monkeypatch):
    """A warm-up waits while another process holds the lock, and releases it when done."""
    import tempfile
    import threading

    from filelock import FileLock

    from baselines.evaluation import runner

    monkeypatch.setattr(runner, "_WARMED", {})
    path = Path(tempfile.gettempdir()) / f"acodwa-numba-{runner._ROOT_KEY}.lock"
    other = FileLock(path, thread_local=False)
    other.acquire()
    task = EpisodeTask("open", TINY_ENV, PolicySpec(spec="test_evaluation:TracingPolicy"), 7)
    done = threading.Event()
    worker = threading.Thread(target=lambda: (runner.warm_up_policy(task), done.set()))
    worker.start()
    assert not done.wait(0.5), "the warm-up ran while the lock was held elsewhere"
    other.release()
    assert done.wait(30), "the warm-up did not run after the lock was released"
    worker.join()
    with FileLock(path, timeout=0):  # raises Timeout if the warm-up kept the lock
        pass


def test_near_misses_use_the_env_threshold():
    def near(distance):
        env = TINY_ENV | {"physics": {"near_miss_distance": distance}}
        res = run_episode(EpisodeTask("open", env, PolicySpec(spec=RANDOM), 3))
        return sum(r["near_misses"] for r in res.rows)

    assert near(0.0) == 0
    assert near(2.0) > 0  # the walls of the 10 m floor are within 2 m at the start
