"""``python -m acodwa_env.layouts --seed 3 --out maps/``: the layout generator's command line."""

from acodwa_env.layouts.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
