# gesturecli: `make demo` runs the paper's pipeline on sample_data/, `make test` the tests.
# Both set up .venv themselves on a fresh machine.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
GCLI   := $(BIN)/gesturecli

.PHONY: setup test test-all lint demo bench sample-data clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

setup: $(STAMP)

## test: the test suite (fast; slow kill-trials are in test-all)
test: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

## test-all: every test, slow robustness trials included
test-all: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check gesturecli tests benchmarks

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py --output docs/benchmarks.md

include mk/demo.mk

clean:
	rm -rf out .pytest_cache .ruff_cache
