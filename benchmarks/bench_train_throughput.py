"""Training throughput of the PPO learner: env steps/s while SB3 PPO trains, per backend.

Builds the exact vector env of ``agents.train`` for a train config, once per ``vec_backend``
(``supersuit``: black death + Markov vector env + ``num_cpus`` subprocesses; ``native``:
``acodwa_env.vector_env`` batches in ``num_cpus`` processes), in the same run, then measures:

- ``rollout``: the vector env alone under random actions (no learner), agent-steps/s;
- ``ppo``: ``model.learn`` for ``--steps`` agent-steps with evaluation and checkpoints off
  (rollout collection + gradient updates), agent-steps/s and env-steps/s
  (env-steps = agent-steps / n_robots: one ``env.step`` moves every robot).

Usage::

    python benchmarks/bench_train_throughput.py [--config configs/train/small.yaml]
        [--steps 65536] [--n-envs 8] [--num-cpus 2] [--backends supersuit native]
        [--rounds 2] [--json out.json]

``native_over_supersuit`` is the ratio of the best PPO agent-steps/s of each backend.

The machine is shared: report the load average printed with the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from typing import Any

import numpy as np


def measure(cfg: Any, steps: int) -> dict[str, Any]:
    """Rollout and PPO agent-steps/s of ``agents.train``'s vector env for one config."""
    from agents.train import checkpoint_metadata, env_config, make_vec_env, new_model

    target = env_config(cfg)
    venv = make_vec_env(cfg, target, seed=0)
    n_slots = venv.num_envs
    rng = np.random.default_rng(0)
    venv.reset()
    pool = [rng.uniform(-1, 1, (n_slots, *venv.action_space.shape)) for _ in range(64)]
    for k in range(20):
        venv.step(pool[k % 64])
    n_vec = max(1, steps // (4 * n_slots))
    t0 = time.perf_counter()
    for k in range(n_vec):
        venv.step(pool[k % 64])
    rollout = n_vec * n_slots / (time.perf_counter() - t0)

    model = new_model(cfg, venv, checkpoint_metadata(cfg, target))
    model.learn(cfg.ppo.n_steps * n_slots)  # warm-up: one rollout + update
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    done = model.num_timesteps - cfg.ppo.n_steps * n_slots
    venv.close()
    return {
        "vec_backend": cfg.vec_backend,
        "n_envs": cfg.n_envs,
        "num_cpus": cfg.num_cpus,
        "n_robots": target.n_robots,
        "agent_slots": n_slots,
        "rollout_agent_steps_per_s": round(rollout),
        "ppo_agent_steps_per_s": round(done / wall),
        "ppo_env_steps_per_s": round(done / wall / target.n_robots),
        "ppo_wall_s": round(wall, 1),
        "ppo_agent_steps": int(done),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="configs/train/small.yaml")
    p.add_argument("--steps", type=int, default=65_536, help="agent-steps of PPO to time")
    p.add_argument("--n-envs", type=int, help="override n_envs")
    p.add_argument("--num-cpus", type=int, help="override num_cpus")
    p.add_argument(
        "--backends", nargs="+", default=["supersuit", "native"], help="vec_backend values"
    )
    p.add_argument("--rounds", type=int, default=1, help="repeat the backends (order reversed)")
    p.add_argument("--json", help="write the figures to this file")
    args = p.parse_args()

    import torch

    from agents.config import load_train_config

    over = []
    if args.n_envs is not None:
        over.append(f"n_envs={args.n_envs}")
    if args.num_cpus is not None:
        over.append(f"num_cpus={args.num_cpus}")
    runs = []
    order = list(args.backends)
    for _ in range(args.rounds):
        for backend in order:
            cfg = load_train_config(args.config, [*over, f"vec_backend={backend}"])
            torch.set_num_threads(cfg.torch_threads)
            runs.append(measure(cfg, args.steps))
            print(json.dumps(runs[-1]), flush=True)
        order.reverse()
    best = {
        b: max(r["ppo_agent_steps_per_s"] for r in runs if r["vec_backend"] == b)
        for b in args.backends
    }
    out: dict[str, Any] = {
        "config": args.config,
        "runs": runs,
        "ppo_agent_steps_per_s_best": best,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
    }
    if "native" in best and "supersuit" in best:
        out["native_over_supersuit"] = round(best["native"] / best["supersuit"], 2)
    print(json.dumps(out, indent=2))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
