# Two entry points for a fresh machine: `make demo` and `make test`.
# Each creates .venv if needed and installs what it needs itself.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= demo_out
LINT   := rigctl tests $(wildcard benchmarks analysis examples)

.PHONY: demo test lint typecheck venv clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-test: $(VENV)/.installed pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

venv: $(VENV)/.installed

## The main job: a real procedure on the simulated bench, recorded to MCAP and analysed.
demo: $(VENV)/.installed
	$(BIN)/rigctl plan procedures/smoke.toml
	$(BIN)/rigctl run procedures/smoke.toml --out $(OUT)
	$(BIN)/rigctl analyze "$$(ls -t $(OUT)/*.mcap | head -n 1)"

lint: $(VENV)/.installed-test
	$(BIN)/ruff check $(LINT)
	$(BIN)/ruff format --check $(LINT)
	$(BIN)/lint-imports

typecheck: $(VENV)/.installed-test
	$(BIN)/mypy

## The whole suite: lint, types, import layering, tests.
test: lint typecheck
	$(BIN)/python -m pytest

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .mypy_cache .ruff_cache
