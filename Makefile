# Two entry points for a fresh machine: `make demo` and `make test`.
# Each creates .venv if needed and installs what it needs itself.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= demo_out
LINT   := rigctl tests $(wildcard benchmarks analysis examples)

# pytest workers: one per core (-n auto; on 2 cores that is -n 2). The real-time CAN tests
# keep 100 ms watchdogs, which more workers than cores would starve. WORKERS=0: no workers.
WORKERS ?= auto
# --dist loadscope: a module's tests run on one worker, so its module-scoped fixtures (simulated
# and recorded runs) are made once, not once per worker; --no-loadscope-reorder: the modules are
# handed out in the order tests/conftest.py gives them (those with slow tests first)
PYTEST  := $(BIN)/python -m pytest -n $(WORKERS) --dist loadscope --no-loadscope-reorder

#: lint, as one shell command (make test runs it and mypy beside the first compile)
LINT_CMDS := $(BIN)/ruff check $(LINT) && $(BIN)/ruff format --check $(LINT) && $(BIN)/lint-imports

.PHONY: demo test test-fast lint typecheck venv clean

# The packages are installed by uv when it can reach the index (the same packages from the same
# index, in ~5 s instead of ~55 s: it fetches and unpacks them in parallel), and by pip otherwise:
# uv does not read pip's configuration, so a lab whose index is set only in pip.conf still gets
# its install. --native-tls: the system's certificates, as pip uses them.
UV_INSTALL  := $(BIN)/uv pip install --quiet --native-tls --python $(BIN)/python
PIP_INSTALL := $(BIN)/python -m pip install --quiet
install = $(UV_INSTALL) $(1) 2>/dev/null || $(PIP_INSTALL) $(1)

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet 'uv>=0.9,<1' || true

$(VENV)/.installed: $(BIN)/python pyproject.toml
	$(call install,-e .)
	touch $@

$(VENV)/.installed-test: $(VENV)/.installed pyproject.toml
	$(call install,-e '.[test]')
	touch $@

venv: $(VENV)/.installed

## The main job: a real procedure on the simulated bench, recorded to MCAP and analysed.
demo: $(VENV)/.installed
	$(BIN)/rigctl plan procedures/smoke.toml
	$(BIN)/rigctl run procedures/smoke.toml --out $(OUT)
	$(BIN)/rigctl analyze "$$(ls -t $(OUT)/*.mcap | head -n 1)"

lint: $(VENV)/.installed-test
	$(LINT_CMDS)

typecheck: $(VENV)/.installed-test
	$(BIN)/mypy

## The whole suite: lint, types, import layering, tests (and the 15 slowest tests, to keep it fast).
## The first compile of the model, the bench and the analysis (tests/_warm_up.py, one core: no
## worker compiles them then; ~40 s on a fresh clone: no cache) starts once rigctl is installed
## and runs beside the install of the test extras, lint and mypy (the other core): it needs
## nothing of the extras (tests/helpers/cli.py imports no pytest). The wall-clock tests (-m realtime) run afterwards on their own: any other process on
## the machine, a worker or mypy, starves their 100 ms watchdogs and pacing bounds. Their node
## and host share one interpreter, and on a shared virtual machine that interpreter's threads
## can wait over 100 ms for each other even at load 1 (a "stall" no fault caused): the tests that
## failed run once more, on their own (--last-failed), and a test failing twice fails the suite.
## They are collected from tests/ only: rigctl's doctests carry no marker, and collecting them
## imports every module of rigctl (~8 s of CPU on one core while the other has nothing to do).
## Bytecode caches are written (even under PYTHONDONTWRITEBYTECODE): each of the `rigctl`
## processes the tests start then reads rigctl's modules instead of compiling them again.
## Once mypy is done, and while the compile still runs, the tests are collected once
## (--collect-only, COLLECT): that writes the test modules as pytest rewrites their asserts, and
## rigctl's modules, to those caches; each worker then collects in ~4 s of CPU instead of ~9.
COLLECT := $(BIN)/python -m pytest --collect-only -q -p no:cacheprovider
test: export PYTHONDONTWRITEBYTECODE =
test: $(VENV)/.installed
	$(BIN)/python -m tests._warm_up & warm=$$!; \
	$(MAKE) --no-print-directory $(VENV)/.installed-test && \
		sh -xc '$(LINT_CMDS) && $(BIN)/mypy && $(COLLECT) >/dev/null'; checked=$$?; \
	wait $$warm && exit $$checked
	$(PYTEST) --durations=15 -m "not realtime"
	$(BIN)/python -m pytest -q -m realtime tests || \
		{ echo "--- the wall-clock tests that failed, once more:"; \
		  $(BIN)/python -m pytest -q -m realtime --last-failed --last-failed-no-failures none tests; }

## The inner loop: tests only, without the full procedures and long simulations (-m slow).
## Narrow it further with ARGS, e.g. `make test-fast ARGS="-x tests/procedure"`.
test-fast: $(VENV)/.installed-test
	$(PYTEST) -q -m "not slow" $(ARGS)

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .mypy_cache .ruff_cache
