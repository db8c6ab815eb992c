# gesturecli: `make demo` runs the paper's pipeline on sample_data/, `make test` the tests.
# Both set up .venv themselves on a fresh machine.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
GCLI   := $(BIN)/gesturecli

.PHONY: setup test test-shuffled test-all lint demo bench sample-data clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

setup: $(STAMP)

## test: the test suite in file order (fast; slow kill-trials are in test-all).
## test-shuffled: the same in a random order (pytest-randomly; SEED=N to repeat one).
test: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow" -p no:randomly

SEED ?= $(shell date +%s)
test-shuffled: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow" -p randomly --randomly-seed=$(SEED)

## test-all: every test, slow robustness trials included
test-all: $(STAMP)
	$(BIN)/python -m pytest -q -p no:randomly

lint: $(STAMP)
	$(BIN)/ruff check gesturecli tests benchmarks

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py --output docs/benchmarks.md

include mk/demo.mk

clean:
	rm -rf out .pytest_cache .ruff_cache
