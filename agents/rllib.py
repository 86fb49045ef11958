"""Optional: parameter-shared PPO with RLlib (``ray[rllib]==2.60.0``, extra ``ray``).

The same parallel env (``observation="flat"``) through RLlib's ``ParallelPettingZooEnv``, one
policy module shared by every robot. Robots that finish early simply leave the step dicts
(RLlib's multi-agent episodes allow that; no black-death padding). RLlib pins
``gymnasium==1.2.2``; install it in its own virtual environment (docs/rl.md)::

    python -m agents.rllib configs/env/small_open.yaml --iterations 2

This is a cross-check of the environment with a second learner library; the supported learner
is ``agents.train`` (SB3).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from acodwa_env.config import load_config


def env_creator(env_config: dict[str, Any]) -> Any:
    """RLlib env factory: the warehouse env with flat observations, wrapped for RLlib."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from acodwa_env.env import WarehouseEnv

    return ParallelPettingZooEnv(WarehouseEnv(dict(env_config), overrides=["observation=flat"]))


def build_algorithm(
    env_config: dict[str, Any],
    *,
    seed: int = 0,
    train_batch_size: int = 1000,
    minibatch_size: int = 250,
    num_epochs: int = 2,
) -> Any:
    """A RLlib PPO algorithm with one module shared by all robots (no extra processes)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.tune.registry import register_env

    register_env("acodwa_warehouse", env_creator)
    cfg = (
        PPOConfig()
        .environment("acodwa_warehouse", env_config=dict(env_config))
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda aid, *a, **k: "shared")
        .env_runners(num_env_runners=0, rollout_fragment_length="auto")
        .training(
            train_batch_size=train_batch_size, minibatch_size=minibatch_size, num_epochs=num_epochs
        )
        .debugging(seed=seed)
    )
    return cfg.build_algo()


def main(argv: Sequence[str] | None = None) -> int:
    """Trains a few iterations and prints the episode return."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("env", help="env config YAML")
    p.add_argument("overrides", nargs="*", help="dotted env overrides")
    p.add_argument("--iterations", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_intermixed_args(argv)
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        algo = build_algorithm(
            load_config(args.env, list(args.overrides) or None).model_dump(), seed=args.seed
        )
        for k in range(args.iterations):
            res = algo.train()
            ret = res.get("env_runners", {}).get("episode_return_mean")
            print(f"iteration {k + 1}: env steps {res.get('num_env_steps_sampled_lifetime')}, "
                  f"episode return {ret}")  # fmt: skip
        algo.stop()
    finally:
        ray.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
