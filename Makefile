# Two entry points for a fresh machine: `make demo` (main job) and `make test` (what CI runs).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fresh lint bench results clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch first: the CPU wheel on this machine; installing stable-baselines3 first pulls CUDA.
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m baselines.evaluate configs/experiments/quick.yaml

test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2

# What CI runs: a fresh clone of HEAD in an empty temporary folder, then `make test` there.
test-fresh:
	bash .ci/run

lint: $(STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check . && $(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_env.py

# The benchmark protocol end to end (docs/evaluation.md, Suites): both suites at HEAD, then
# docs/results.md from them. Interrupted runs continue where they stopped.
results: $(STAMP)
	$(BIN)/python -m baselines.evaluate configs/experiments/paper.yaml --resume
	$(BIN)/python -m baselines.evaluate configs/experiments/generalization.yaml --resume
	$(BIN)/python scripts/paper_results.py results/paper --generalization results/generalization --out docs/results.md

clean:
	rm -rf $(VENV) results runs .pytest_cache
