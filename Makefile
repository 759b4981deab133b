# biodyn — two commands: `make demo` (the main job) and `make test` (the suite).
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo lint test test-fast test-slow bench clean

# the editable install compiles the native kernel (setup.py: src/biodyn/engines/_native/kernel.cpp, about 15 s;
# without a C++ compiler a warning and the Python path, fatal under CI=true); a kernel.cpp edit reinstalls, so
# recompiles
$(STAMP): pyproject.toml setup.py src/biodyn/engines/_native/kernel.cpp src/biodyn/engines/_native/build.py
	test -x $(BIN)/python || $(PY) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[dev]"
	$(BIN)/python -c "from biodyn.engines._native import kernel_status as k; ok, w = k(); print('biodyn: native kernel', w if ok else 'NOT USABLE, the Python path runs: ' + w)"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/biodyn demo --out demo

# ruff (pyflakes, pycodestyle errors, isort, numpy docstrings) and mypy on src/, as configured in pyproject.toml
lint: $(STAMP)
	$(BIN)/ruff check src && $(BIN)/mypy src

# the lint, then the whole suite, long integration tests and reproductions included, in one process (CI's command;
# not measured on xdist workers). PYTEST_ARGS adds pytest options to the three test targets, e.g.
# `make test PYTEST_ARGS="-n 2 --dist loadgroup"` (a module's fixtures built once, as for test-fast)
PYTEST_ARGS ?=
test: $(STAMP) lint
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

# unit, property and small integration tests: without the tests marked `slow`, Hypothesis' `fast` profile, on
# pytest-xdist workers, one per core and at most 4 (each worker imports and collects the suite, about 3 s of CPU);
# `loadgroup`: the tests of a file that share a module-scoped fixture run on one worker (tests/conftest.py groups
# them), the others go to whichever worker is free. `make test-fast WORKERS=0` runs them in this one process
WORKERS ?= auto
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow" --hypothesis-profile=fast -n $(WORKERS) --maxprocesses=4 --dist loadgroup $(PYTEST_ARGS)

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow $(PYTEST_ARGS)

bench: $(STAMP)
	for f in benchmarks/bench_*.py; do $(BIN)/python $$f || exit 1; done

clean:
	rm -rf $(VENV) demo build *.egg-info src/*.egg-info src/biodyn/engines/_native/_kernel*.so
