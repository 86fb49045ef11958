"""Evaluation run folders under hostile use: two runs at once, user files, unwritable folders.

A run holds an OS file lock on its folder (``filelock``), ``--overwrite`` deletes only what the
manifest says the tool wrote, a first run refuses to replace a user's summary, and a results
file that is gone or empty is reported as lost, not as repairable (docs/reliability.md,
"Concurrent runs and run folders").
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from baselines.evaluate import main
from baselines.evaluation import EvaluationError, ResultsCorruptError, run_experiment
from baselines.evaluation.recorder import read_csv_rows
from baselines.evaluation.report import LOCK_FILE, MANIFEST

ROOT = Path(__file__).resolve().parent.parent
EXPERIMENT = """\
name: folders
scenarios:
  open: {env: {layout: open_10x10, n_robots: 2, max_cycles: 30}}
policies: [{spec: "acodwa_env.policy:RandomPolicy", label: random}]
seeds: {count: 3}
trajectory_seeds: 3
plots: false
"""


@pytest.fixture
def exp_file(tmp_path: Path) -> Path:
    path = tmp_path / "exp.yaml"
    path.write_text(EXPERIMENT)
    return path


def _run(exp_file: Path, out: Path, *args: str) -> int:
    return main([str(exp_file), "--output", str(out), "--no-progress", *args])


def test_a_second_run_on_a_locked_folder_is_refused(exp_file: Path, tmp_path: Path) -> None:
    """Two --resume runs on one folder both wrote: 64 and 54 rows instead of 32."""
    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from filelock import FileLock; "
         f"lock = FileLock({str(out / LOCK_FILE)!r}); lock.acquire(); print('locked', flush=True); "
         "time.sleep(60)"],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        from baselines.evaluation import load_experiment

        exp, _ = load_experiment(exp_file)
        with pytest.raises(EvaluationError, match=r"is in use by another run"):
            run_experiment(exp, exp_file, output=out, resume=True, progress=False)
        assert not (out / "results.csv").exists()
    finally:
        holder.kill()
        holder.wait()
    assert _run(exp_file, out, "--resume") == 0  # the lock dies with its process
    assert len(read_csv_rows(out / "results.csv")) == 6


@pytest.mark.slow
def test_two_concurrent_cli_resumes_leave_no_duplicate_rows(exp_file: Path, tmp_path: Path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "baselines.evaluate", str(exp_file), "--output", str(out),
           "--resume", "--no-progress"]  # fmt: skip
    procs = [subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE, text=True)]
    time.sleep(0.3)
    procs.append(subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE, text=True))
    codes = [p.wait(timeout=120) for p in procs]
    errors = [p.stderr.read() if p.stderr else "" for p in procs]
    rows = read_csv_rows(out / "results.csv")
    keys = [(r["seed"], r["robot"]) for r in rows]
    assert len(keys) == len(set(keys)), "duplicate rows"
    print("exit codes", codes, "rows", len(rows))
    if codes != [0, 0]:  # the usual case: they overlapped and one was refused
        assert sorted(codes) == [0, 2], errors
        assert any("is in use by another run" in e for e in errors), errors
    assert _run(exp_file, out, "--resume") == 0
    assert len(read_csv_rows(out / "results.csv")) == 6


def test_overwrite_deletes_only_what_the_tool_wrote(exp_file: Path, tmp_path: Path) -> None:
    """--overwrite deleted user files in plots/, video/ and trajectories/."""
    out = tmp_path / "run"
    assert _run(exp_file, out) == 0
    written = (out / MANIFEST).read_text().split()
    assert "results.csv" in written and "summary.md" in written
    npz = sorted((out / "trajectories").glob("*.npz"))
    assert len(npz) == 3 and all(str(p.relative_to(out)) in written for p in npz)
    mine = [out / "plots" / "mine.png", out / "video" / "talk.mp4", out / "trajectories" / "x.txt",
            out / "notes.md"]  # fmt: skip
    for p in mine:
        p.parent.mkdir(exist_ok=True)
        p.write_text("user data")
    exp_one = tmp_path / "exp1.yaml"
    exp_one.write_text(EXPERIMENT.replace("trajectory_seeds: 3", "trajectory_seeds: 1"))
    assert _run(exp_one, out, "--overwrite") == 0
    assert all(p.read_text() == "user data" for p in mine)
    assert len(list((out / "trajectories").glob("*.npz"))) == 1  # the old 3 went, 1 new


def test_first_run_keeps_a_users_summary(exp_file: Path, tmp_path: Path, capsys) -> None:
    """A first run replaced a user's summary.md."""
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.md").write_text("my notes")
    assert _run(exp_file, out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "summary.md was not written by this tool" in err[0]
    assert (out / "summary.md").read_text() == "my notes"
    assert not (out / "results.csv").exists()


def test_unwritable_output_folder_is_exit_2_and_one_line(exp_file: Path, tmp_path, capsys):
    """It gave a raw traceback and exit 1 (the docs promise exit 2 and one line)."""
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert _run(exp_file, blocker / "run") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot be written" in err[0] and "choose another --output" in err[0]


@pytest.mark.parametrize("damage", ["delete", "empty"])
def test_lost_results_file_is_reported_as_lost(
    exp_file: Path, tmp_path: Path, capsys, damage: str
) -> None:
    """A deleted or emptied CSV got a message recommending --repair, which cannot fix it."""
    out = tmp_path / "run"
    assert _run(exp_file, out) == 0
    if damage == "delete":
        (out / "results.csv").unlink()
    else:
        (out / "results.csv").write_bytes(b"")
    for extra in ([], ["--repair"]):
        with pytest.raises(ResultsCorruptError, match=r"lists 3 episodes, which are lost"):
            from baselines.evaluation import load_experiment

            exp, _ = load_experiment(exp_file)
            run_experiment(exp, exp_file, output=out, resume=True, repair=bool(extra),
                           progress=False)  # fmt: skip
    assert _run(exp_file, out, "--resume", "--repair") == 2
    assert "--repair cannot recreate them" in capsys.readouterr().err
    assert _run(exp_file, out, "--overwrite") == 0
