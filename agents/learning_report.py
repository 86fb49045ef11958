r"""The learning measurement of docs/rl.md: a trained checkpoint against its reference policy.

``small``: the PPO checkpoint against the random policy on the same evaluation seeds (50 by
default, disjoint from the training-time evaluation seeds), plus the learning curve of the run
(``eval.csv``) as a PNG::

    python -m agents.learning_report small --checkpoint agents/checkpoints/ppo_small.zip \\
        --run runs/train/small --plot docs/img/rl_small_curve.png --json runs/train/small.json

``dwa``: the ``ppo_dwa`` checkpoint against ``aco_dwa_fixed`` (the same ACO + DWA with the
fixed weights it starts from) on the paper's multi-robot handling scenario::

    python -m agents.learning_report dwa --checkpoint agents/checkpoints/ppo_dwa.zip \\
        --env configs/env/paper_multi.yaml n_robots=4 max_cycles=600 --episodes 6

Both go through :func:`agents.callbacks.evaluate_episodes` (the Policy interface, one fresh policy
per robot, the runner's per-agent seeds).
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from acodwa_env.config import load_config
from agents.callbacks import evaluate_episodes


def learning_curve(eval_csv: Path, png: Path, title: str) -> None:
    """Plots success rate and collisions per robot-episode against agent-steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(csv.DictReader(eval_csv.open()))
    steps = [int(r["timesteps"]) / 1e6 for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(steps, [float(r["success_rate"]) for r in rows], "o-", label="success rate")
    ax.set_xlabel("agent-steps (millions)")
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1.05)
    ax2 = ax.twinx()
    ax2.plot(
        steps, [float(r["collisions_per_robot_episode"]) for r in rows], "s--", color="tab:red",
        label="collisions / robot-episode",
    )  # fmt: skip
    ax2.set_ylabel("collisions per robot-episode", color="tab:red")
    ax2.set_ylim(bottom=0)
    wall = [float(r["wall_s"]) for r in rows]
    ax.set_title(f"{title} (wall {wall[-1] / 60:.0f} min)" if wall else title)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="center right")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)


def _timed(name: str, make: Any, env: Any, seeds: list[int]) -> dict[str, Any]:
    t0 = time.perf_counter()
    m = evaluate_episodes(make, env, seeds)
    m["wall_s"] = round(time.perf_counter() - t0, 1)
    print(name, json.dumps(m))
    return m


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("mode", choices=["small", "dwa"])
    p.add_argument("overrides", nargs="*", help="env overrides, e.g. n_robots=4")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--env", default="configs/env/small_open.yaml")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=20_000, help="first evaluation seed")
    p.add_argument("--run", help="run folder whose eval.csv is plotted")
    p.add_argument("--plot", help="PNG path of the learning curve")
    p.add_argument("--json", help="write the figures here")
    p.add_argument("--no-reference", action="store_true", help="skip random / aco_dwa_fixed")
    args = p.parse_intermixed_args(argv)
    env = load_config(args.env, list(args.overrides) or None)
    seeds = [args.seed + k for k in range(args.episodes)]
    out: dict[str, Any] = {"env": args.env, "overrides": args.overrides, "seeds": seeds[:1]}
    out["n_episodes"] = len(seeds)
    if args.mode == "small":
        from acodwa_env.policy import RandomPolicy
        from agents.ppo import PPOPolicy

        out["ppo"] = _timed("ppo", lambda: PPOPolicy(checkpoint=args.checkpoint), env, seeds)
        if not args.no_reference:
            out["random"] = _timed("random", RandomPolicy, env, seeds)
    else:
        from agents.ppo import PPODWAPolicy
        from baselines.registry import make_policy

        out["ppo_dwa"] = _timed(
            "ppo_dwa", lambda: PPODWAPolicy(checkpoint=args.checkpoint), env, seeds
        )
        if not args.no_reference:
            out["aco_dwa_fixed"] = _timed(
                "aco_dwa_fixed", lambda: make_policy("aco_dwa_fixed"), env, seeds
            )
    if args.run and args.plot:
        learning_curve(Path(args.run) / "eval.csv", Path(args.plot), f"PPO, {Path(args.env).stem}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
