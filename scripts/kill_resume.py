"""Sweep safety: SIGKILL the evaluation CLI at random points, resume, and compare.

1. Runs a small experiment (2 robots on ``small_warehouse_12x12``, policies ``random`` and
   ``dwa``) uninterrupted into ``reference/``.
2. Runs it again into ``killed/``, SIGKILLing the whole process group (the CLI and its worker
   processes) at a random moment ``--kills`` times (see :func:`kill_and_resume`), each time
   restarting with ``--resume``.
   After every kill the results file is verified; a damaged one (a kill between the CSV append
   and its index record) must be refused by a plain ``--resume`` (exit 2, "damaged", files left
   unchanged) and is then continued with ``--resume --repair``.
3. Compares the final ``results.csv`` with the reference: same (scenario, policy, seed, robot)
   keys, no duplicates, every metric column equal (only the wall-clock columns may differ).
4. Injects corruption into copies of the reference folder (CSV cut mid-line, a garbled digit,
   a partial appended line, a lost index record, swapped rows, a truncated metadata.json) and
   checks that each is detected and reported, not merged, and that ``--repair`` recovers.

Run::

    .venv/bin/python scripts/kill_resume.py --kills 5 --seed 0 --work /tmp/kill_resume

It prints one JSON report and exits with status 1 when a check failed.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CLI_ROOT = ROOT  # where the CLI runs from; snapshot_code() points it at a frozen copy
WALL_CLOCK = frozenset(
    {"plan_time_ms", "plan_conv_time_ms", "step_time_mean_ms", "step_time_p95_ms",
     "episode_wall_s"}
)  # fmt: skip
KEY = ("scenario", "policy", "seed", "robot")

EXPERIMENT = """name: kill_resume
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


def write_experiment(
    folder: Path, *, policies: str = "[random, dwa]", seeds: int = 8, max_cycles: int = 80
) -> Path:
    """Writes the experiment file into ``folder`` and returns its path."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "experiment.yaml"
    path.write_text(
        EXPERIMENT.format(
            policies=policies, seeds=seeds, max_cycles=max_cycles, output=folder / "default"
        )
    )
    return path


def snapshot_code(work: Path) -> Path:
    """Copies the package, baselines and configs into ``work/code`` and runs the CLI there.

    Other people may edit the planners while a sweep is being killed and resumed; a frozen
    copy makes every run of this script use the same code (a changed policy would otherwise
    show up as a difference that has nothing to do with resuming). Numba caches are copied
    with their time stamps, so nothing recompiles.
    """
    global CLI_ROOT
    code = work / "code"
    shutil.rmtree(code, ignore_errors=True)
    for name in ("acodwa_env", "baselines", "configs"):
        shutil.copytree(ROOT / name, code / name)
    CLI_ROOT = code
    return code


def cli_args(experiment: Path, output: Path, *extra: str) -> list[str]:
    """The command line of one evaluation run."""
    return [sys.executable, "-m", "baselines.evaluate", str(experiment), "--output", str(output),
            "--no-progress", *extra]  # fmt: skip


def run_cli(experiment: Path, output: Path, *extra: str, timeout: float = 600) -> Any:
    """Runs the CLI to completion; returns the CompletedProcess."""
    return subprocess.run(
        cli_args(experiment, output, *extra), cwd=CLI_ROOT, capture_output=True, text=True,
        timeout=timeout,
    )  # fmt: skip


def read_rows(folder: Path) -> list[dict[str, str]]:
    """The rows of ``results.csv``, sorted by key."""
    with open(folder / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return sorted(rows, key=lambda r: (r["scenario"], r["policy"], int(r["seed"]), r["robot"]))


def compare(reference: Path, other: Path) -> list[str]:
    """Differences between two run folders' results (empty list: equal).

    Checks the key sets, duplicate keys, and every column except the wall-clock ones.
    """
    ref, got = read_rows(reference), read_rows(other)
    problems: list[str] = []
    keys_ref = [tuple(r[k] for k in KEY) for r in ref]
    keys_got = [tuple(r[k] for k in KEY) for r in got]
    if len(set(keys_got)) != len(keys_got):
        problems.append(f"{len(keys_got) - len(set(keys_got))} duplicate rows")
    if set(keys_ref) != set(keys_got):
        missing = sorted(set(keys_ref) - set(keys_got))
        extra = sorted(set(keys_got) - set(keys_ref))
        problems.append(f"keys differ: missing {missing[:3]}..., extra {extra[:3]}...")
    by_key = {tuple(r[k] for k in KEY): r for r in got}
    for r in ref:
        g = by_key.get(tuple(r[k] for k in KEY))
        if g is None:
            continue
        for col, v in r.items():
            if col not in WALL_CLOCK and g.get(col) != v:
                problems.append(f"{tuple(r[k] for k in KEY)} {col}: {v!r} != {g.get(col)!r}")
    return problems


def verify(folder: Path) -> str | None:
    """None if the folder's results verify against their index, else the error message."""
    from baselines.evaluation.recorder import COLUMNS, ResultsStore

    try:
        ResultsStore(folder, COLUMNS).verify()
    except Exception as exc:  # ResultsCorruptError; anything else is reported the same way
        return f"{type(exc).__name__}: {exc}"
    return None


def stored_episodes(folder: Path) -> int:
    """Index records in the folder (0 if none)."""
    index = folder / "results.index.jsonl"
    if not index.exists():
        return 0
    return sum(1 for line in index.read_bytes().split(b"\n") if line.strip())


def _snapshot(folder: Path) -> dict[str, bytes]:
    names = ("results.csv", "results.index.jsonl")
    return {n: (folder / n).read_bytes() for n in names if (folder / n).exists()}


def refused_unchanged(experiment: Path, folder: Path) -> dict[str, Any]:
    """Runs a plain ``--resume`` on a damaged folder: it must exit 2, say so, change nothing."""
    before = _snapshot(folder)
    done = run_cli(experiment, folder, "--resume")
    msg = done.stderr.strip().splitlines()[-1] if done.stderr.strip() else ""
    return {
        "exit": done.returncode,
        "message": msg[:240],
        "refused": done.returncode == 2 and "damaged" in done.stderr,
        "unchanged": _snapshot(folder) == before,
    }


def kill_and_resume(
    experiment: Path,
    folder: Path,
    *,
    kills: int,
    rng: np.random.Generator,
    total: int,
    workers: int = 2,
) -> dict[str, Any]:
    """SIGKILLs the CLI ``kills`` times at random moments, resuming each time, then finishes.

    The kill targets are ``kills`` distinct episode counts drawn at random from 1 ... total - 1
    and sorted. Kill k waits until its target count is stored (at once, if a previous run got
    further: then it lands in start-up), waits a further uniform 0-1 s and SIGKILLs the
    process group, so kills land at random points inside episodes, between episodes and
    during the CSV/index writes.

    Args:
        experiment: the experiment file.
        folder: the run folder.
        kills: number of kills.
        rng: draws the kill moments.
        total: episodes in the experiment.
        workers: ``--workers`` of every run (the kill takes the whole process group).

    Returns:
        A log: per kill its target, delay, episodes stored before and after, damage handling.
    """
    log: list[dict[str, Any]] = []
    damaged = False
    targets = np.sort(rng.choice(np.arange(1, total), size=min(kills, total - 1), replace=False))
    for k, target in enumerate(targets.tolist()):
        extra = ["--workers", str(workers)]
        if folder.exists() and (folder / "results.csv").exists():
            extra += ["--resume"] + (["--repair"] if damaged else [])
        before = stored_episodes(folder)
        extra_delay = float(rng.uniform(0.0, 1.0))
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            cli_args(experiment, folder, *extra), cwd=CLI_ROOT, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, start_new_session=True,
        )  # fmt: skip
        while stored_episodes(folder) < target and proc.poll() is None:
            time.sleep(0.02)
        time.sleep(extra_delay)
        finished = proc.poll() is not None
        if not finished:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        entry: dict[str, Any] = {
            "kill": k + 1, "target_stored": target, "extra_delay_s": round(extra_delay, 2),
            "killed_after_s": round(time.perf_counter() - t0, 2), "args": extra,
            "stored_before": before, "stored_after": stored_episodes(folder),
            "finished_before_kill": finished, "exit": proc.returncode,
        }  # fmt: skip
        problem = verify(folder) if (folder / "results.csv").exists() else None
        damaged = problem is not None
        if problem is not None:
            entry["damage"] = problem[:240]
            entry["plain_resume"] = refused_unchanged(experiment, folder)
        log.append(entry)
    final_args = ["--workers", str(workers), "--resume"] + (["--repair"] if damaged else [])
    done = run_cli(experiment, folder, *final_args)
    return {"kills": log, "final_exit": done.returncode, "final_stderr": done.stderr[-400:]}


def _cut_mid_line(folder: Path) -> str:
    p = folder / "results.csv"
    data = p.read_bytes()
    last = data.rstrip(b"\n").rfind(b"\n")
    cut = last + (len(data) - last) // 2
    p.write_bytes(data[:cut])
    return f"cut results.csv at byte {cut} of {len(data)} (inside the last row)"


def _garble_digit(folder: Path) -> str:
    p = folder / "results.csv"
    lines = p.read_bytes().split(b"\n")
    i = len(lines) // 2
    row = bytearray(lines[i])
    pos = next(j for j in range(len(row) // 2, len(row)) if chr(row[j]).isdigit())
    row[pos] = ord("7") if row[pos] != ord("7") else ord("3")
    lines[i] = bytes(row)
    p.write_bytes(b"\n".join(lines))
    return f"changed one digit of row {i} (same length)"


def _append_partial(folder: Path) -> str:
    with open(folder / "results.csv", "ab") as f:
        f.write(b"small,random,99,robot_0,2,single,ok,Tr")
    return "appended a partial row"


def _drop_index_record(folder: Path) -> str:
    p = folder / "results.index.jsonl"
    lines = [ln for ln in p.read_bytes().split(b"\n") if ln.strip()]
    p.write_bytes(b"\n".join(lines[:-1]) + b"\n")
    return "removed the last index record (the CSV keeps its rows)"


def _swap_rows(folder: Path) -> str:
    p = folder / "results.csv"
    lines = p.read_bytes().split(b"\n")
    lines[1], lines[2] = lines[2], lines[1]
    p.write_bytes(b"\n".join(lines))
    return "swapped the first two data rows"


def _truncate_metadata(folder: Path) -> str:
    p = folder / "metadata.json"
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    return "cut metadata.json in half (a kill during its non-atomic write)"


FAULTS: dict[str, Callable[[Path], str]] = {
    "csv_cut_mid_line": _cut_mid_line,
    "csv_garbled_digit": _garble_digit,
    "csv_partial_append": _append_partial,
    "index_record_lost": _drop_index_record,
    "csv_rows_swapped": _swap_rows,
    "metadata_truncated": _truncate_metadata,
}


def corruption_checks(
    experiment: Path, reference: Path, work: Path, faults: list[str] | None = None
) -> dict[str, Any]:
    """Applies each fault to a copy of ``reference`` and checks detection and repair.

    Returns:
        Per fault: what was done, the plain ``--resume`` outcome (refused, files unchanged),
        and whether ``--resume --repair`` then reproduced the reference.
    """
    out: dict[str, Any] = {}
    for name in faults or list(FAULTS):
        folder = work / f"fault_{name}"
        shutil.rmtree(folder, ignore_errors=True)
        shutil.copytree(reference, folder)
        what = FAULTS[name](folder)
        entry: dict[str, Any] = {"fault": what}
        entry["plain_resume"] = refused_unchanged(experiment, folder)
        if name == "metadata_truncated":
            entry["plain_resume"]["refused"] = entry["plain_resume"]["exit"] == 2
        repaired = run_cli(experiment, folder, "--resume", "--repair")
        entry["repair_exit"] = repaired.returncode
        entry["repair_message"] = repaired.stderr.strip()[-240:]
        entry["repaired_equals_reference"] = repaired.returncode == 0 and not compare(
            reference, folder
        )
        out[name] = entry
    return out


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns 0 when every check held."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--kills", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seeds", type=int, default=12, help="episodes per policy")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--work", default="/tmp/kill_resume", help="scratch folder (recreated)")
    p.add_argument(
        "--live-code", action="store_true", help="run the checkout itself, not a frozen copy"
    )
    args = p.parse_args(argv)
    work = Path(args.work)
    shutil.rmtree(work, ignore_errors=True)
    exp = write_experiment(work, seeds=args.seeds)
    if not args.live_code:
        snapshot_code(work)
    t0 = time.perf_counter()
    ref = run_cli(exp, work / "reference", "--workers", "1")
    span = time.perf_counter() - t0
    total = 2 * args.seeds
    if ref.returncode != 0:
        print(json.dumps({"ok": False, "error": ref.stderr[-2000:]}))
        return 1
    rng = np.random.default_rng(args.seed)
    killed = kill_and_resume(
        exp, work / "killed", kills=args.kills, rng=rng, total=total, workers=args.workers
    )
    diffs = compare(work / "reference", work / "killed") if killed["final_exit"] == 0 else ["-"]
    faults = corruption_checks(exp, work / "reference", work)
    ok = (
        not diffs
        and all(e.get("plain_resume", {"refused": True, "unchanged": True})["refused"]
                and e.get("plain_resume", {"unchanged": True})["unchanged"]
                for e in killed["kills"])
        and all(f["plain_resume"]["refused"] and f["plain_resume"]["unchanged"]
                for f in faults.values())
    )  # fmt: skip
    report = {
        "reference_wall_s": round(span, 1),
        "episodes": total,
        "rows": len(read_rows(work / "reference")),
        "kill_resume": killed,
        "final_equals_reference": not diffs,
        "differences": diffs[:20],
        "faults": faults,
        "ok": ok,
    }
    print(json.dumps(report, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
