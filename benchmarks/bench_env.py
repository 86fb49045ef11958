"""Env steps/s of acodwa_env against peer environments measured in the same run.

The method is the peers' (``benchmarks/peers/bench_peers.py``): random actions pre-generated in a
pool of 256 action sets, episodes long enough that no reset happens inside the timed loop, 7
repetitions of about one second each, median reported; reset cost measured separately. One
"step" is one call to ``env.step`` with an action for every robot (32-ray lidar, the default 8
substeps, paper layout).

Usage::

    python benchmarks/bench_env.py [--peers-python peers-venv/bin/python] [--reps 7]
    python benchmarks/bench_env.py --baseline-rev 8fa162a --robots 4 16 64

``--baseline-rev REV`` times this tree's env against commit REV's (``git archive`` of its
``acodwa_env`` into a temporary folder, run by the same interpreter), the two alternating
repetition by repetition in two worker processes, and reports the ratio.

The peers run in their own virtual environment (``bash benchmarks/peers/setup_peers.sh DIR``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import acodwa_env

POOL = 256
PEER_SCRIPT = Path(__file__).resolve().parent / "peers" / "bench_peers.py"


def time_ours(n: int, reps: int, target_s: float, workers: int = 0) -> dict[str, float]:
    env = acodwa_env.parallel_env(
        n_robots=n, max_cycles=1_000_000, obstacles={"n_workers": workers}
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    agents = list(env.agents)
    pool = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in agents} for _ in range(POOL)]
    for i in range(50):
        env.step(pool[i % POOL])
    per_step = []
    k = 0
    for _ in range(reps):
        steps = 0
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < target_s:
            for _ in range(50):
                env.step(pool[k % POOL])
                k += 1
            steps += 50
        per_step.append((time.perf_counter() - t0) / steps)
    resets = []
    for s in range(20):
        t0 = time.perf_counter()
        env.reset(seed=s)
        resets.append(time.perf_counter() - t0)
    return {
        "steps_per_s": 1.0 / statistics.median(per_step),
        "reset_ms": 1e3 * statistics.median(resets),
    }


def serve(n: int) -> None:
    """Worker mode (``--worker N``): one env, one repetition per stdin line.

    A line ``S`` asks for about S seconds of steps; the answer is the wall and the CPU seconds
    per step (the process's own CPU time, which other jobs on a shared machine disturb less).
    """
    env = acodwa_env.parallel_env(n_robots=n, max_cycles=1_000_000, obstacles={"n_workers": 0})
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    agents = list(env.agents)
    pool = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in agents} for _ in range(POOL)]
    for i in range(50):
        env.step(pool[i % POOL])
    k = 0
    print("ready", flush=True)
    for line in sys.stdin:
        target_s = float(line)
        steps = 0
        t0, c0 = time.perf_counter(), time.process_time()
        while time.perf_counter() - t0 < target_s:
            for _ in range(50):
                env.step(pool[k % POOL])
                k += 1
            steps += 50
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        print(wall / steps, cpu / steps, flush=True)


def time_against_baseline(rev: str, n: int, reps: int, target_s: float) -> dict[str, float]:
    """Steps/s of this tree's env and of commit ``rev``'s, interleaved repetition by repetition.

    ``rev``'s ``acodwa_env`` is extracted with ``git archive`` into a temporary folder and runs
    in a worker process with that folder first on ``PYTHONPATH`` (same interpreter, same
    packages); this tree's env runs in an identical worker.
    """
    root = Path(__file__).resolve().parent.parent
    tmp = Path(tempfile.mkdtemp(prefix="acodwa_baseline_"))
    archive = subprocess.run(
        ["git", "-C", str(root), "archive", rev, "acodwa_env"], capture_output=True, check=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive, check=True)
    workers = {}
    for name, path in (("current", root), ("baseline", tmp)):
        env = dict(os.environ, PYTHONPATH=str(path))
        workers[name] = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker", str(n)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=tmp,
        )  # fmt: skip
    for w in workers.values():
        assert w.stdout is not None and w.stdout.readline().strip() == "ready"
    per: dict[str, list[float]] = {name: [] for name in workers}
    cpu: dict[str, list[float]] = {name: [] for name in workers}
    for rep in range(reps + 1):  # the first round is a warm-up
        for name, w in workers.items():
            assert w.stdin is not None and w.stdout is not None
            w.stdin.write(f"{target_s}\n")
            w.stdin.flush()
            wall_s, cpu_s = (float(x) for x in w.stdout.readline().split())
            if rep:
                per[name].append(wall_s)
                cpu[name].append(cpu_s)
    for w in workers.values():
        assert w.stdin is not None
        w.stdin.close()
        w.wait(timeout=60)
    shutil.rmtree(tmp, ignore_errors=True)
    cur = 1.0 / statistics.median(per["current"])
    base = 1.0 / statistics.median(per["baseline"])
    cur_cpu = 1.0 / statistics.median(cpu["current"])
    base_cpu = 1.0 / statistics.median(cpu["baseline"])
    return {
        "steps_per_s": cur,
        "baseline_steps_per_s": base,
        "ratio": cur / base,
        "steps_per_cpu_s": cur_cpu,
        "baseline_steps_per_cpu_s": base_cpu,
        "cpu_ratio": cur_cpu / base_cpu,
    }


def time_peer(python: str, env: str, n: int, reps: int) -> float | None:
    cmd = [python, str(PEER_SCRIPT), "--env", env, "--n", str(n), "--reps", str(reps)]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=True).stdout
    except (subprocess.SubprocessError, OSError) as exc:
        print(f"peer {env} N={n} failed: {exc}", file=sys.stderr)
        return None
    rec = json.loads(out.strip().splitlines()[-1])
    return float(rec["steps_per_s_median"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--peers-python", default=None, help="python of the peers venv")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--target-s", type=float, default=1.0)
    ap.add_argument("--robots", type=int, nargs="+", default=[4, 16, 64])
    ap.add_argument("--out", default=None, help="write the JSON records here")
    ap.add_argument(
        "--baseline-rev", default=None, help="also time this git revision's env, interleaved"
    )
    ap.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker is not None:
        serve(args.worker)
        return
    if args.baseline_rev:
        recs = []
        for n in args.robots:
            rec = {"n": n, "baseline_rev": args.baseline_rev}
            rec |= time_against_baseline(args.baseline_rev, n, args.reps, args.target_s)
            rec["load_average_1min"] = os.getloadavg()[0]
            recs.append(rec)
            print(json.dumps(recs[-1]), flush=True)
        rev = args.baseline_rev
        print(f"\n| robots | steps/s | {rev} steps/s | ratio | per CPU-s | {rev} | CPU ratio |")
        print("|---|---|---|---|---|---|---|")
        for r in recs:
            print(
                f"| {r['n']} | {r['steps_per_s']:,.0f} | {r['baseline_steps_per_s']:,.0f} | "
                f"{r['ratio']:.2f}x | {r['steps_per_cpu_s']:,.0f} | "
                f"{r['baseline_steps_per_cpu_s']:,.0f} | {r['cpu_ratio']:.2f}x |"
            )
        if args.out:
            Path(args.out).write_text(json.dumps(recs, indent=2))
        return
    rows = []
    for n in args.robots:
        ours = time_ours(n, args.reps, args.target_s)
        mpe = rware = None
        if args.peers_python and n <= 16:
            mpe = time_peer(args.peers_python, "mpe", n, args.reps)
            rware = time_peer(args.peers_python, "rware", n, args.reps)
        rows.append({"n": n, **ours, "mpe": mpe, "rware": rware})
        print(json.dumps(rows[-1]), flush=True)
    print(
        "\n| robots | acodwa_env steps/s | reset ms | MPE simple_spread | ratio | RWARE | ratio |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        cells = [f"{r['n']}", f"{r['steps_per_s']:,.0f}", f"{r['reset_ms']:.1f}"]
        for peer in (r["mpe"], r["rware"]):
            cells += (
                ["-", "-"] if peer is None else [f"{peer:,.0f}", f"{r['steps_per_s'] / peer:.2f}x"]
            )
        print("| " + " | ".join(cells) + " |")
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
