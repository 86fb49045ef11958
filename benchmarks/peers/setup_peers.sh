#!/usr/bin/env bash
# Builds the virtual environment of the peer environments that benchmarks/bench_env.py compares
# acodwa_env with. The peers are not project dependencies and never enter the project's .venv.
#
# Usage: bash benchmarks/peers/setup_peers.sh [VENV_DIR]   (default: peers-venv)
# Then:  python benchmarks/bench_env.py --peers-python VENV_DIR/bin/python
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="${1:-peers-venv}"
python="${PYTHON:-python3}"

"$python" -m venv "$venv"
"$venv/bin/python" -m pip install -q --upgrade pip
# torch first, as the CPU wheel: vmas would otherwise pull a CUDA build.
"$venv/bin/python" -m pip install -q torch==2.13.0
"$venv/bin/python" -m pip install -q -r "$here/requirements.txt"
echo "peers ready: $venv/bin/python $here/bench_peers.py --env mpe --n 4"
