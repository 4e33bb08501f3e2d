# The README's commands. Every target sets itself up; setup reinstalls only when pyproject.toml
# changed since the last install.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# Extras to install: `make test EXTRAS=dev,ray` also installs Ray (CI does, for tests/test_ray.py).
EXTRAS ?= dev
comma := ,
STAMP := $(VENV)/.installed-$(subst $(comma),-,$(EXTRAS))

.PHONY: setup lint format test bench quickstart

setup: $(STAMP)

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

# torch first, pinned to the CPU build on this disk, so the range in pyproject.toml is already met
# and pip pulls no CUDA build.
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --disable-pip-version-check torch==2.13.0
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[$(EXTRAS)]'
	touch $(STAMP)

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports --no-cache  # a cache can hide a new package's imports

format: setup
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

# pytest exits 5 when it collects no test, which fails this target: an empty run never passes.
# Two pytest processes, one torch thread each (tests/conftest.py): 12-14 min on 2 cores (2026-12-24).
# loadgroup keeps the tests of a module marked xdist_group on one process: tests/test_ray.py's
# beside the one Ray head they share, and those of each module with module-scoped fixtures
# (a tiny sweep, pipeline, dataset), which each process would otherwise build again.
test: setup lint
	$(BIN)/pytest -q -n 2 --dist loadgroup -m "not expensive"

# The main job: collect demonstrations, pretrain, fine-tune and evaluate (configs/quickstart.yaml).
quickstart: setup
	$(BIN)/python scripts/quickstart.py --config configs/quickstart.yaml

bench: setup
	$(BIN)/python scripts/bench.py --out bench.json
