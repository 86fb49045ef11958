"""The evaluation's Ray backend on a local Ray instance gives the rows of the local backend.

Ray (``ray[rllib]==2.60.0``) pins gymnasium 1.2.2, so it lives in its own virtual environment
(docs/evaluation.md, "Ray"); without it this test is skipped. It is marked slow: starting Ray
takes seconds to minutes.
"""

import csv
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray")

ROOT = Path(__file__).resolve().parents[1]
WALL = {
    "plan_time_ms",
    "plan_conv_time_ms",
    "step_time_mean_ms",
    "step_time_p95_ms",
    "episode_wall_s",
}

EXPERIMENT = """
name: ray_smoke
scenarios:
  small:
    env: {layout: small_warehouse_12x12, n_robots: 2, max_cycles: 60}
policies: [random, dwa]
seeds: {count: 2, base: 0}
baseline: dwa
workers: 2
"""


def _rows(path: Path) -> dict:
    out = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            key = (r["scenario"], r["policy"], r["seed"], r["robot"])
            out[key] = {k: v for k, v in r.items() if k not in WALL}
    return out


@pytest.mark.slow
def test_ray_backend_matches_local(tmp_path):
    exp = tmp_path / "ray.yaml"
    exp.write_text(EXPERIMENT)
    base = [sys.executable, "-m", "baselines.evaluate", str(exp), "--no-plots", "--no-progress"]
    for name, extra in (("ray", ["--backend", "ray"]), ("local", [])):
        out = tmp_path / name
        done = subprocess.run(
            [*base, "--output", str(out), *extra], cwd=ROOT, capture_output=True, text=True,
            timeout=600, check=False,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr[-2000:]
    ray_rows, local_rows = (
        _rows(tmp_path / "ray" / "results.csv"),
        _rows(tmp_path / "local" / "results.csv"),
    )
    assert len(ray_rows) == 8
    assert ray_rows == local_rows
