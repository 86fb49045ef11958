"""Steps/s of peer multi-agent environments, random actions, no rendering, one process.

Runs in the peers' own virtual environment (``bash benchmarks/peers/setup_peers.sh DIR``), never
in the project's: it imports nothing from the project and only numpy besides the peer package.

Method (the same as ``benchmarks/bench_env.py`` uses for acodwa_env, see docs/performance.md):

- one step is one ``env.step`` call with an action for every agent;
- the random actions are drawn before timing, a pool of :data:`POOL` action sets cycled by the
  timed loop, so that the loop measures the environment, not the sampler;
- episodes are made longer than the whole measurement, so no reset happens inside the timed
  loop; the reset is timed separately (median of 5);
- the steps per repetition are calibrated to about ``--target-s`` seconds from 20 steps after
  10 warm-up steps; one warm-up repetition, then ``--reps`` repetitions; the median is reported.

Usage::

    PEERS/bin/python benchmarks/peers/bench_peers.py --env {mpe,rware,vmas,pistonball,pogema}
        --n N [--num-envs K] [--reps 7] [--target-s 1.0] [--torch-threads T] [--out f.jsonl]

Prints one JSON record (``steps_per_s_median`` and the spread, reset time, package versions,
interpreter, peak memory) and appends it to ``--out`` if given.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import platform
import resource
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Pre-generated action sets, cycled by the timed loop.
POOL = 256
#: An episode length no measurement reaches.
NEVER = 10**9


@dataclass
class Peer:
    """One peer environment ready to time.

    Attributes:
        step: ``step(i)`` advances the environment with the ``i``-th pooled action set.
        reset: resets the environment.
        info: scenario description and package versions, copied into the record.
        scale: environments advanced by one step (``num_envs`` for a batched simulator).
    """

    step: Callable[[int], object]
    reset: Callable[[], object]
    info: dict[str, Any] = field(default_factory=dict)
    scale: int = 1


def version(package: str) -> str | None:
    """Installed version of ``package``, or None if it is not installed."""
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def discrete_pool(n: int, n_actions: int = 5) -> list[list[int]]:
    """:data:`POOL` random joint actions of ``n`` agents with ``n_actions`` choices each."""
    rng = np.random.default_rng(0)
    return [rng.integers(0, n_actions, size=n).tolist() for _ in range(POOL)]


def make_mpe(n: int, args: argparse.Namespace) -> Peer:
    """MPE ``simple_spread`` (mpe2), PettingZoo parallel API, discrete actions."""
    from mpe2 import simple_spread_v3

    env = simple_spread_v3.parallel_env(N=n, max_cycles=NEVER, continuous_actions=False)
    env.reset(seed=0)
    pool = [dict(zip(env.agents, actions, strict=True)) for actions in discrete_pool(n)]
    return Peer(
        step=lambda i: env.step(pool[i % POOL]),
        reset=lambda: env.reset(seed=1),
        info={
            "scenario": "simple_spread_v3 parallel_env, discrete actions",
            "pkg": {"mpe2": version("mpe2"), "pettingzoo": version("pettingzoo")},
        },
    )


def make_rware(n: int, args: argparse.Namespace) -> Peer:
    """RWARE (robotic warehouse, grid world), gymnasium API, one joint action tuple a step."""
    import gymnasium as gym
    import rware  # noqa: F401  (registers the environments)

    env_id = f"rware-{args.rware_size}-{n}ag-v2"
    env = gym.make(env_id, max_steps=NEVER, disable_env_checker=True)
    env.reset(seed=0)
    pool = [tuple(actions) for actions in discrete_pool(n)]
    return Peer(
        step=lambda i: env.step(pool[i % POOL]),
        reset=lambda: env.reset(seed=1),
        info={
            "scenario": env_id,
            "pkg": {"rware": version("rware"), "gymnasium": version("gymnasium")},
        },
    )


def make_vmas(n: int, args: argparse.Namespace) -> Peer:
    """VMAS ``navigation`` on the CPU (torch), ``--num-envs`` environments batched."""
    import torch
    import vmas

    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)
    env = vmas.make_env(
        scenario="navigation",
        num_envs=args.num_envs,
        device="cpu",
        continuous_actions=True,
        seed=0,
        max_steps=None,
        n_agents=n,
    )
    env.reset()
    pool = [[env.get_random_action(agent) for agent in env.agents] for _ in range(POOL)]
    return Peer(
        step=lambda i: env.step(pool[i % POOL]),
        reset=env.reset,
        info={
            "scenario": f"navigation (12 lidar rays per agent), num_envs={args.num_envs}, cpu",
            "torch_threads": torch.get_num_threads(),
            "pkg": {"vmas": version("vmas"), "torch": version("torch")},
        },
        scale=args.num_envs,
    )


def make_pistonball(n: int, args: argparse.Namespace) -> Peer:
    """PettingZoo ``pistonball`` (pymunk physics, pixel observations), continuous actions."""
    from pettingzoo.butterfly import pistonball_v6

    env = pistonball_v6.parallel_env(n_pistons=n, continuous=True, max_cycles=NEVER)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [
        {agent: rng.uniform(-1, 1, size=(1,)).astype(np.float32) for agent in env.agents}
        for _ in range(POOL)
    ]
    return Peer(
        step=lambda i: env.step(pool[i % POOL]),
        reset=lambda: env.reset(seed=1),
        info={
            "scenario": f"pistonball_v6 n_pistons={n}, continuous (pixel observations, pymunk)",
            "pkg": {"pettingzoo": version("pettingzoo"), "pymunk": version("pymunk")},
        },
    )


def make_pogema(n: int, args: argparse.Namespace) -> Peer:
    """POGEMA 64 x 64 grid (discrete, no physics); not in the recipe, ``pip install pogema``."""
    from pogema import GridConfig, pogema_v0

    config = GridConfig(
        num_agents=n,
        size=64,
        density=0.3,
        seed=1,
        max_episode_steps=NEVER,
        obs_radius=5,
        on_target="restart",
    )
    env = pogema_v0(grid_config=config)
    env.reset()
    pool = discrete_pool(n)
    return Peer(
        step=lambda i: env.step(pool[i % POOL]),
        reset=env.reset,
        info={
            "scenario": "pogema_v0 64x64, density 0.3, obs_radius 5, on_target=restart",
            "pkg": {"pogema": version("pogema"), "gymnasium": version("gymnasium")},
        },
    )


#: Peer name -> constructor.
PEERS: dict[str, Callable[[int, argparse.Namespace], Peer]] = {
    "mpe": make_mpe,
    "rware": make_rware,
    "vmas": make_vmas,
    "pistonball": make_pistonball,
    "pogema": make_pogema,
}


def steps_per_repetition(peer: Peer, target_s: float) -> int:
    """Steps that take about ``target_s`` seconds, from 20 timed steps after 10 warm-up steps."""
    for i in range(10):
        peer.step(i)
    t0 = time.perf_counter()
    for i in range(20):
        peer.step(i)
    per_step = (time.perf_counter() - t0) / 20
    return int(min(max(target_s / max(per_step, 1e-9), 50), 50_000))


def time_steps(peer: Peer, n_steps: int, reps: int) -> list[float]:
    """Seconds per step of one warm-up and ``reps`` timed repetitions (the warm-up dropped)."""
    per_step = []
    k = 0
    for rep in range(reps + 1):
        t0 = time.perf_counter()
        for i in range(k, k + n_steps):
            peer.step(i)
        elapsed = time.perf_counter() - t0
        k += n_steps
        if rep > 0:
            per_step.append(elapsed / n_steps)
    return per_step


def time_resets(peer: Peer, n: int = 5) -> float:
    """Median seconds of ``n`` resets."""
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        peer.reset()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def summary(per_step: list[float], scale: int) -> dict[str, float | int]:
    """Median, fastest and slowest repetition, as µs per step and steps per second."""
    median = statistics.median(per_step)
    return {
        "us_per_step_median": median * 1e6,
        "us_per_step_min": min(per_step) * 1e6,
        "us_per_step_max": max(per_step) * 1e6,
        "steps_per_s_median": 1.0 / median,
        "steps_per_s_min": 1.0 / max(per_step),
        "steps_per_s_max": 1.0 / min(per_step),
        "throughput_per_s_median": scale / median,
        "reps": len(per_step),
    }


def main() -> None:
    """Times one peer and prints its record as one JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", required=True, choices=sorted(PEERS))
    ap.add_argument("--n", type=int, required=True, help="number of agents")
    ap.add_argument("--num-envs", type=int, default=1, help="batched environments (vmas)")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--target-s", type=float, default=1.0, help="seconds per repetition")
    ap.add_argument("--torch-threads", type=int, default=0, help="0: torch's default (vmas)")
    ap.add_argument("--rware-size", default="small", help="rware map size: tiny, small, ...")
    ap.add_argument("--tag", default="", help="free text copied into the record")
    ap.add_argument("--out", default=None, help="append the JSON record to this file")
    args = ap.parse_args()
    if args.n < 1 or args.reps < 1 or args.num_envs < 1 or args.target_s <= 0:
        ap.error(
            f"--n {args.n}, --reps {args.reps}, --num-envs {args.num_envs} must be >= 1 and "
            f"--target-s {args.target_s} > 0"
        )

    t0 = time.perf_counter()
    try:
        peer = PEERS[args.env](args.n, args)
    except ImportError as exc:
        raise SystemExit(
            f"peer {args.env!r} needs a package that {sys.prefix} lacks ({exc}): run this with "
            "the python of the peers venv (`bash benchmarks/peers/setup_peers.sh DIR`; pogema "
            "is not in it: `DIR/bin/pip install pogema==1.4.0`)"
        ) from exc
    make_s = time.perf_counter() - t0
    n_steps = steps_per_repetition(peer, args.target_s)
    per_step = time_steps(peer, n_steps, args.reps)
    record = {
        "bench": "peer",
        "env": args.env,
        "n_agents": args.n,
        "num_envs": args.num_envs,
        "steps_per_rep": n_steps,
        "make_s": round(make_s, 3),
        "reset_us_median": time_resets(peer) * 1e6,
        "tag": args.tag,
        **peer.info,
        **summary(per_step, peer.scale),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        "python": platform.python_version(),
        "ts": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    line = json.dumps(record, sort_keys=True)
    print(line, flush=True)
    if args.out:
        with open(args.out, "a", encoding="utf-8") as f:
            f.write(line + "\n")


if __name__ == "__main__":
    main()
