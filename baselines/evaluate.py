"""The baseline evaluation: ``python -m baselines.evaluate configs/experiments/quick.yaml``.

Runs every scenario x policy x seed of an experiment file into a run folder (results.csv,
metadata.json, summary.md, plots, video); see docs/evaluation.md. Errors in the experiment, the
policies or the output folder are reported before any episode runs, with exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from acodwa_env.errors import AcodwaError
from baselines.evaluation import plots
from baselines.evaluation.experiment import load_experiment, parse_policy_list, scenario_configs
from baselines.evaluation.runner import run_experiment


def _csv(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def _seeds(text: str) -> list[int] | dict[str, int]:
    """``"5"`` -> seeds 0..4; ``"3,7,9"`` -> that list; ``"10:20"`` -> 10..19."""
    try:
        if ":" in text:
            a, b = text.split(":", 1)
            seeds: list[int] | dict[str, int] = list(range(int(a), int(b)))
        elif "," in text:
            seeds = [int(s) for s in _csv(text)]
        else:
            seeds = {"count": int(text), "base": 0}
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--seeds {text!r}: give a count (5), a list (3,7,9) or a range (10:20)"
        ) from None
    if not seeds or (isinstance(seeds, dict) and seeds["count"] < 1):
        raise argparse.ArgumentTypeError(
            f"--seeds {text!r} selects no seed; a range a:b needs a < b (10:20), a count >= 1"
        )
    if isinstance(seeds, list) and min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"--seeds {text!r}: seeds are >= 0")
    return seeds


def _positive(text: str) -> int:
    """An int >= 1 (``--workers``, ``--episodes``, ``--limit``)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not >= 1")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = argparse.ArgumentParser(
        prog="acodwa-evaluate", description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )  # fmt: skip
    p.add_argument("experiment", help="experiment YAML (configs/experiments/<name>.yaml)")
    p.add_argument("--output", help="run folder (default: the experiment's output)")
    p.add_argument("--resume", action="store_true", help="skip the episodes already stored")
    p.add_argument(
        "--repair",
        action="store_true",
        help="with --resume: cut a damaged results file back to its last verified episode",
    )
    p.add_argument(
        "--allow-code-change",
        action="store_true",
        help="with --resume: continue results made by other code (env, planners, agents)",
    )
    p.add_argument("--overwrite", action="store_true", help="delete earlier outputs in the folder")
    p.add_argument("--workers", type=_positive, help="parallel local processes (>= 1)")
    p.add_argument("--episodes", type=_positive, help="use only the first N seeds")
    p.add_argument("--seeds", type=_seeds, help="seeds: a count, a list or a range")
    p.add_argument(
        "--policies",
        type=_csv,
        help="comma-separated labels of the file, or new specs (ppo:<path>)",
    )
    p.add_argument("--scenarios", type=_csv, help="comma-separated scenario names to run")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", help="Ray cluster address (with --backend ray)")
    p.add_argument("--limit", type=_positive, help="run at most N new episodes, then stop")
    p.add_argument("--no-plots", action="store_true", help="skip plots and video")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return p  # fmt: skip


def _plots(folder: Path, exp: Any, envs: Any) -> None:
    """Plots and video of a finished run (under the folder's lock)."""
    plots.make_all(folder, exp, envs)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``acodwa-evaluate``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        exp, path = load_experiment(
            args.experiment, {"seeds": args.seeds, "episodes": args.episodes}
        )
        updates: dict = {}
        if args.policies:
            updates["policies"] = parse_policy_list(args.policies, exp)
        if args.scenarios:
            unknown = sorted(set(args.scenarios) - set(exp.scenarios))
            if unknown:
                raise AcodwaError(
                    f"--scenarios {unknown} not in the experiment ({sorted(exp.scenarios)})"
                )
            updates["scenarios"] = {n: exp.scenarios[n] for n in args.scenarios}
        if args.no_plots:
            updates |= {"plots": False, "video": None}
        exp = exp.model_validate(exp.model_dump() | updates) if updates else exp
        envs = scenario_configs(exp, path)
        outcome = run_experiment(
            exp, path, output=args.output, workers=args.workers, backend=args.backend,
            address=args.address, resume=args.resume, overwrite=args.overwrite,
            repair=args.repair, allow_code_change=args.allow_code_change, limit=args.limit,
            progress=not args.no_progress, after=lambda folder: _plots(folder, exp, envs),
        )  # fmt: skip
    except AcodwaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(
        f"{outcome.episodes_run} episodes run, {outcome.episodes_skipped} already done; "
        f"results in {outcome.folder} (summary.md, results.csv)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
