"""Command line of the layout generator: ``python -m acodwa_env.layouts --seed 3 --out maps/``."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from acodwa_env.errors import ConfigError, LayoutError
from acodwa_env.layouts.generator import generate_layout, save_preview
from acodwa_env.layouts.writers import save_layout


def parse_seeds(text: str) -> list[int]:
    """``"3"`` -> [3], ``"0:4"`` -> [0, 1, 2, 3], ``"1,5"`` -> [1, 5]."""
    try:
        if ":" in text:
            lo, hi = text.split(":", 1)
            return list(range(int(lo), int(hi)))
        return [int(s) for s in text.split(",")]
    except ValueError:
        raise ConfigError(f"seeds {text!r}: give N, A:B or A,B,C") from None


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: write generated maps as ASCII and MovingAI files, or a PNG preview."""
    parser = argparse.ArgumentParser(
        prog="python -m acodwa_env.layouts",
        description="Write generated warehouse maps (ASCII and MovingAI) or a PNG preview.",
    )
    parser.add_argument("--seed", type=int, help="one layout seed")
    parser.add_argument("--seeds", help="several seeds: N,M or A:B")
    parser.add_argument("--out", type=Path, help="folder for generated_<seed>.txt and .map")
    parser.add_argument("--preview", type=Path, help="PNG file with the layouts drawn")
    args = parser.parse_args(argv)
    seeds = [args.seed] if args.seed is not None else []
    if args.seeds:
        seeds += parse_seeds(args.seeds)
    if not seeds or not (args.out or args.preview):
        parser.error("give --seed or --seeds, and --out and/or --preview")
    try:
        if args.out:
            args.out.mkdir(parents=True, exist_ok=True)
            for seed in seeds:
                lay = generate_layout(seed)
                for suffix in (".txt", ".map"):
                    print(save_layout(lay, args.out / f"{lay.name}{suffix}"))
        if args.preview:
            print(save_preview(seeds, args.preview))
    except (ConfigError, LayoutError) as exc:
        parser.exit(2, f"error: {exc}\n")
    return 0
