"""Env steps/s of acodwa_env against peer environments measured in the same run.

The method is the peers' (``benchmarks/peers/bench_peers.py``): random actions pre-generated in a
pool of 256 action sets, episodes long enough that no reset happens inside the timed loop, 7
repetitions of about one second each, median reported; reset cost measured separately. One
"step" is one call to ``env.step`` with an action for every robot (32-ray lidar, the default 8
substeps, paper layout).

Usage::

    python benchmarks/bench_env.py [--peers-python peers-venv/bin/python] [--reps 7]

The peers run in their own virtual environment (``bash benchmarks/peers/setup_peers.sh DIR``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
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
    args = ap.parse_args()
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
