# Two entry points: `make test` and `make demo`. Both create or reuse .venv.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test demo lint venv clean

venv: $(STAMP)

# torch is pinned to the CPU build first: an unpinned torch pulls a multi-GB CUDA build.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	$(BIN)/secenv warmup  # numba compiles the kernels once here, not in the first run's workers
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/ruff check secenv baselines tests benchmarks examples
	$(BIN)/mypy  # the secenv package ([tool.mypy] in pyproject.toml): any error fails
	$(BIN)/python -m pytest -n auto  # one worker per core (pytest-xdist)

demo: $(STAMP)
	$(BIN)/secenv demo

lint: $(STAMP)
	$(BIN)/ruff check secenv baselines tests benchmarks examples
	$(BIN)/ruff format --check secenv baselines tests benchmarks examples
	$(BIN)/mypy

clean:
	rm -rf $(VENV) runs .pytest_cache .hypothesis .mypy_cache
