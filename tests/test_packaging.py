"""What a wheel holds: every package folder, the shipped configs and layouts, a working example."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = """
import acodwa_env
from baselines.registry import make_policy

env = acodwa_env.parallel_env("paper_single", max_cycles=40)
obs, infos = env.reset(seed=0)
policy = make_policy("aco_dwa", **{"global_planner.params.n_iterations": 5})
policy.reset(env.unwrapped.episode_context("robot_0"), seed=0)
while env.agents:
    obs, *_ = env.step({"robot_0": policy.act(obs["robot_0"])})
print("example ran", acodwa_env.__file__)
"""


def _listed_packages() -> set[str]:
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    return set(cfg["packages"])


def test_every_package_folder_is_listed_in_pyproject():
    folders = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for pkg in ("acodwa_env", "baselines", "agents")
        for p in (ROOT / pkg).rglob("__init__.py")
    }
    assert folders <= _listed_packages(), sorted(folders - _listed_packages())
    assert "acodwa_configs" in _listed_packages()


@pytest.mark.slow
def test_wheel_installs_outside_the_repository_and_runs_the_example(tmp_path):
    """Build a wheel, install it into a venv in a temporary folder, run the planner example."""
    src = tmp_path / "src"  # a copy, so the build leaves nothing in the checkout
    skip = (".venv", ".git", "build", "dist", "results", "runs", "__pycache__", "*.egg-info")
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*skip))
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels), str(src)],
        check=True,
    )
    (wheel,) = wheels.glob("acodwa_env-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for needed in (
        "acodwa_configs/planners/aco_dwa.yaml",
        "acodwa_configs/env/paper_single.yaml",
        "acodwa_env/layouts/paper_30x30.txt",
        "acodwa_env/layouts/movingai/warehouse-10-20-10-2-1.map",
    ):
        assert needed in names, needed
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", str(wheel)], check=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(
        [str(py), "-c", EXAMPLE], cwd=work, env=env, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "example ran" in out.stdout and str(venv) in out.stdout, out.stdout
