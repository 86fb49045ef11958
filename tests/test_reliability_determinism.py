"""Determinism: same seed, same rollout, across processes, pickling and evaluation workers.

* A rollout hashed in two fresh interpreters (different ``PYTHONHASHSEED``) and in this process
  gives one digest; another seed gives another.
* Pickling: a copy made at reset is bit-exact; copies unpickled from one blob agree bit for
  bit; after a mid-episode pickle the next ``reset()`` is identical in both. Continuing the
  *same* episode after a mid-episode pickle is not faithful (pymunk keeps its contact arbiters
  and warm-start impulses outside the pickle): skipped regression test, see docs/reliability.md.
* The evaluation CLI gives the same results for ``--workers 1`` and ``--workers 2`` on a tiny
  experiment (all metric columns; only the wall-clock columns may differ).
"""

from __future__ import annotations

import csv
import hashlib
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import acodwa_env
from acodwa_env.sim.contacts import KINDS

ROOT = Path(__file__).resolve().parent.parent
CONFIG: dict[str, Any] = {
    "layout": "small_warehouse_12x12",
    "n_robots": 3,
    "max_cycles": 10_000,
    "tasks": {"mode": "handling"},
    "obstacles": {"n_workers": 2, "n_carts": 1},
    "lidar": {"noise_std": 0.02},
}
WALL_CLOCK = {"plan_time_ms", "plan_conv_time_ms", "step_time_mean_ms", "step_time_p95_ms",
              "episode_wall_s"}  # fmt: skip


def _feed(h: Any, value: Any) -> None:
    """Hashes nested observations/infos deterministically (sorted keys, exact bytes)."""
    if isinstance(value, dict):
        for k in sorted(value):
            h.update(str(k).encode())
            _feed(h, value[k])
    elif isinstance(value, (np.ndarray, np.generic, float, int, bool)):
        arr = np.asarray(value)
        h.update(arr.dtype.str.encode() + arr.tobytes())
    else:
        h.update(repr(value).encode())


def _step_digest(h: Any, out: tuple) -> None:
    obs, rew, term, trunc, infos = out
    _feed(h, obs)
    _feed(h, rew)
    _feed(h, term)
    _feed(h, trunc)
    for a in sorted(infos):
        _feed(h, dict(infos[a]))


def rollout_digest(seed: int, steps: int = 150, env: Any = None, start: int = 0) -> str:
    """SHA-256 of a random-action rollout: observations, rewards, flags and infos."""
    h = hashlib.sha256()
    if env is None:
        env = acodwa_env.parallel_env(**CONFIG)
        obs, _ = env.reset(seed=seed)
        _feed(h, obs)
    rng = np.random.default_rng([seed, start])
    for _ in range(steps):
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        _step_digest(h, env.step(acts))
    _feed(h, env.state())
    return h.hexdigest()


_CHILD = """
import sys
sys.path.insert(0, {tests!r})
from test_reliability_determinism import rollout_digest
print(rollout_digest({seed}))
"""


def _digest_in_subprocess(seed: int, hash_seed: str) -> str:
    env = dict(os.environ, PYTHONHASHSEED=hash_seed)
    code = _CHILD.format(tests=str(ROOT / "tests"), seed=seed)
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
        timeout=240, check=True,
    )  # fmt: skip
    return out.stdout.strip().splitlines()[-1]


def test_rollout_is_identical_across_processes() -> None:
    """Two fresh interpreters with different hash seeds and this process agree bit for bit."""
    here = rollout_digest(7)
    assert _digest_in_subprocess(7, "1") == here
    assert _digest_in_subprocess(7, "12345") == here
    assert rollout_digest(8) != here, "the digest does not depend on the seed"


def _lockstep(a: Any, b: Any, steps: int, seed: int, *, strict: bool = True) -> tuple[float, int]:
    """Steps two envs with the same random actions; returns (max |pose diff| m, events compared).

    With ``strict``, asserts that both keep the same live agents, the same collision events and
    observations within 1e-4 at every step.
    """
    rng = np.random.default_rng(seed)
    worst, events = 0.0, 0
    for _ in range(steps):
        assert a.agents == b.agents
        acts = {x: rng.uniform(-1, 1, 2) for x in a.agents}
        out_a, out_b = a.step(acts), b.step(acts)
        if not strict:
            continue
        for x in out_a[4]:
            ia, ib = out_a[4][x], out_b[4][x]
            coll = [f"collisions_{k}" for k in KINDS]
            assert [ia[k] for k in coll] == [ib[k] for k in coll]
            events += sum(ia[k] for k in coll)
            worst = max(worst, float(np.abs(ia["pose"] - ib["pose"]).max()))
            for k in out_a[0][x]:
                np.testing.assert_allclose(out_a[0][x][k], out_b[0][x][k], atol=1e-4)
    return worst, events


def test_pickled_mid_episode_next_episode_is_identical() -> None:
    """Pickled mid-episode, a ``reset()`` without seed starts the same next episode in both.

    The episode's seed sequence, task stream and config travel with the pickle, so the next
    episode (100 steps with contacts, task changes and lidar noise) is bit-exact again.
    """
    env = acodwa_env.parallel_env(**CONFIG)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(60):
        env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
    copy = pickle.loads(pickle.dumps(env))
    assert copy.unwrapped.world is not env.unwrapped.world
    _lockstep(env, copy, 20, seed=1, strict=False)  # the two may drift apart here
    env.reset()
    copy.reset()
    assert rollout_digest(3, 100, env=env, start=2) == rollout_digest(3, 100, env=copy, start=2)


def test_pickled_at_reset_is_bit_exact() -> None:
    """Pickled right after reset (no solver state yet), the copy is bit-exact for 200 steps."""
    env = acodwa_env.parallel_env(**CONFIG)
    env.reset(seed=6)
    copy = pickle.loads(pickle.dumps(env))
    assert rollout_digest(6, 200, env=env, start=1) == rollout_digest(6, 200, env=copy, start=1)


def test_pickled_copies_agree_with_each_other() -> None:
    """Two copies unpickled from one blob mid-episode continue bit-exactly alike."""
    env = acodwa_env.parallel_env(**CONFIG)
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(80):
        env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
    blob = pickle.dumps(env)
    one, two = pickle.loads(blob), pickle.loads(blob)
    assert rollout_digest(4, 150, env=one, start=1) == rollout_digest(4, 150, env=two, start=1)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_regression_pickle_mid_episode_continues_identically(seed: int) -> None:
    """Pickled after 60 steps, the copy leaves the original within a few steps.

    Measured over 300 steps (3 robots, seeds 3/4/5): the copy records 20/24/25 collision events
    against the original's 18/23/22, every extra one a ``static`` begin of a robot already
    touching a shelf, and poses drift up to 1.8 cm. pymunk does not pickle its contact arbiters
    and accumulated joint/contact impulses (viblo/pymunk#181), so touching pairs "begin" again.
    """
    env = acodwa_env.parallel_env(**CONFIG)
    env.reset(seed=seed)
    rng = np.random.default_rng(0)
    for _ in range(60):
        env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
    copy = pickle.loads(pickle.dumps(env))
    worst, _ = _lockstep(env, copy, 300, seed=1)
    assert worst < 1e-6


def test_pickle_changes_nothing_in_the_original() -> None:
    """Pickling an env does not disturb it: pickled and never-pickled envs stay in lockstep."""
    a, b = acodwa_env.parallel_env(**CONFIG), acodwa_env.parallel_env(**CONFIG)
    a.reset(seed=5)
    b.reset(seed=5)
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(1)
    for k in range(40):
        if k % 10 == 0:
            pickle.dumps(a)
        out_a = a.step({x: rng_a.uniform(-1, 1, 2) for x in a.agents})
        out_b = b.step({x: rng_b.uniform(-1, 1, 2) for x in b.agents})
    ha, hb = hashlib.sha256(), hashlib.sha256()
    _step_digest(ha, out_a)
    _step_digest(hb, out_b)
    assert ha.hexdigest() == hb.hexdigest()


# ----------------------------------------------------------------------------- evaluation
def _has_cli() -> bool:
    return (ROOT / "baselines" / "evaluate.py").exists() and (
        ROOT / "configs" / "planners"
    ).is_dir()


TINY_EXPERIMENT = """
name: tiny
scenarios:
  small:
    env: {{layout: small_warehouse_12x12, n_robots: 2, max_cycles: {max_cycles},
           obstacles: {{n_workers: 1}}}}
policies: {policies}
seeds: {{count: {seeds}, base: 0}}
output: {output}
workers: 1
trajectory_seeds: 0
plots: false
video: null
"""


def write_tiny_experiment(
    folder: Path, *, policies: str = "[random, dwa]", seeds: int = 2, max_cycles: int = 60
) -> Path:
    """Writes a tiny experiment file (2 robots on the 12 x 12 layout) and returns its path."""
    path = folder / "tiny.yaml"
    path.write_text(
        TINY_EXPERIMENT.format(
            policies=policies, seeds=seeds, max_cycles=max_cycles, output=folder / "default"
        )
    )
    return path


def frozen_code(folder: Path) -> Path:
    """A copy of the package, baselines and configs, so that both runs see the same code."""
    for name in ("acodwa_env", "baselines", "configs"):
        shutil.copytree(ROOT / name, folder / name)
    return folder


def run_cli(
    experiment: Path, output: Path, *extra: str, cwd: Path = ROOT, timeout: float = 300
) -> Any:
    """Runs ``python -m baselines.evaluate`` (from ``cwd``) and returns the completed process."""
    return subprocess.run(
        [sys.executable, "-m", "baselines.evaluate", str(experiment), "--output", str(output),
         "--no-progress", *extra],
        cwd=cwd, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


def read_results(folder: Path) -> list[dict[str, str]]:
    """The rows of ``results.csv``, sorted by (scenario, policy, seed, robot)."""
    with open(folder / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return sorted(rows, key=lambda r: (r["scenario"], r["policy"], int(r["seed"]), r["robot"]))


def metric_rows(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    """Rows without the wall-clock columns (they differ between any two runs)."""
    return [{k: v for k, v in r.items() if k not in WALL_CLOCK} for r in rows]


@pytest.mark.skipif(not _has_cli(), reason="the evaluation CLI is not in this checkout")
def test_evaluation_workers_1_and_2_agree(tmp_path: Path) -> None:
    """``--workers 1`` and ``--workers 2`` store the same metric values for every episode."""
    exp = write_tiny_experiment(tmp_path)
    code = frozen_code(tmp_path / "code")
    for n in (1, 2):
        done = run_cli(exp, tmp_path / f"w{n}", "--workers", str(n), cwd=code)
        assert done.returncode == 0, done.stderr
    one, two = read_results(tmp_path / "w1"), read_results(tmp_path / "w2")
    assert len(one) == 2 * 2 * 2  # policies x seeds x robots
    assert {r["status"] for r in one} == {"ok"}, [r["error"] for r in one if r["error"]]
    assert metric_rows(one) == metric_rows(two)
    assert len({r["path_length_total"] for r in one}) > 1, "rows are suspiciously identical"
