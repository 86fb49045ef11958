"""docs/rl.md's "Using acodwa_env from ..." section: its snippets exist and the optional ones run.

tests/test_doc_examples.py runs the section's Python snippets with every other doc example; here
are the ones it cannot run by default: the RLlib snippet (Ray lives in its own venv) and the
BenchMARL command line.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from test_doc_examples import extract_examples

ROOT = Path(__file__).resolve().parents[1]
RL_MD = ROOT / "docs" / "rl.md"
HEADING = "## Using acodwa_env from TorchRL / Gymnasium / SB3 / RLlib"


def _section_lines() -> tuple[int, int]:
    """First and last line numbers (1-based) of the section."""
    lines = RL_MD.read_text().splitlines()
    start = lines.index(HEADING)
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    return start + 1, end


def _examples():
    first, last = _section_lines()
    return [e for e in extract_examples(RL_MD) if first < int(e.name.rsplit(":", 1)[1]) < last]


def _bash_blocks() -> list[str]:
    first, last = _section_lines()
    text = "\n".join(RL_MD.read_text().splitlines()[first - 1 : last])
    return re.findall(r"```bash\n(.*?)```", text, flags=re.S)


def _run(code: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=600
    )


def test_the_section_has_its_snippets():
    codes = [e.code for e in _examples()]
    for needle in ("gymnasium.make", "PPO(", "PettingZooWrapper", "ParallelPettingZooEnv",
                   "aec_to_parallel", "torch.as_tensor"):  # fmt: skip
        assert any(needle in c for c in codes), needle
    assert [e.skip_reason is not None for e in _examples()].count(True) == 1  # only RLlib
    assert len(_bash_blocks()) == 1


def test_rllib_snippet_runs_where_ray_is_installed():
    pytest.importorskip("ray", reason="ray[rllib] is not installed (its own venv, docs/rl.md)")
    (rllib,) = [e for e in _examples() if "ParallelPettingZooEnv" in e.code]
    out = _run(rllib.code)
    assert out.returncode == 0, out.stderr[-3000:]


@pytest.mark.slow  # about 30 s on 2 cores (mostly imports)
def test_benchmarl_command_runs(tmp_path):
    pytest.importorskip("benchmarl", reason="BenchMARL is not installed (docs/rl.md)")
    (bash,) = _bash_blocks()
    argv = shlex.split(bash.replace("\\\n", " "))
    assert argv[:3] == ["python", "-m", "agents.benchmarl.run"]
    cmd = [sys.executable, *argv[1:], f"hydra.run.dir={tmp_path}"]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert list(tmp_path.rglob("collection_reward_episode_reward_mean.csv"))
