# The two quick-start commands: `make run` (service) and `make test` (whole suite).
# Each sets up its own virtual environment on a fresh machine.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
HOST ?= 127.0.0.1
PORT ?= 8000
WORKERS ?= 2

.PHONY: setup run test bench bench-service lock clean

# Says each step: on a fresh machine the install takes minutes and should not look hung.
$(VENV)/.installed: pyproject.toml clients/python/pyproject.toml
	@echo "setup: [1/3] creating the virtual environment $(VENV)"
	$(PYTHON) -m venv $(VENV)
	@echo "setup: [2/3] upgrading pip"
	$(PY) -m pip install --quiet --upgrade pip
	@echo "setup: [3/3] installing the client, the service and the test tools (numba, Pinocchio, coal: a few minutes on a fresh machine)"
	$(PY) -m pip install --progress-bar off -e ./clients/python -e '.[test]'
	@echo "setup: done; the first start compiles the planning kernels (a few minutes, once)"
	touch $@

setup: $(VENV)/.installed

run: setup
	$(VENV)/bin/citrus-planner serve --host $(HOST) --port $(PORT) --workers $(WORKERS)

# Two processes for everything but the tests that time a deadline (marker `serial`), then
# those alone, from the files that have them: on the 2-core CI machine the suite took 14
# minutes in one process. The groups are tests/conftest.py's, in its order (long ones
# first). TEST_JOBS=0 runs the first part in this process too.
TEST_JOBS ?= 2
SERIAL_TESTS = $(shell grep -rlF --include='test_*.py' 'mark.serial' tests)
# Bytecode on even where the environment turns it off: pytest caches its rewrite of the ~440
# modules it imports (the tests', hypothesis', schemathesis') only as bytecode, and 15 s of
# each process's collection went to rewriting them again; the services the tests start
# import the app faster too.
test: export PYTHONDONTWRITEBYTECODE =
test: setup
	$(PY) -m pytest -n $(TEST_JOBS) --dist loadgroup --no-loadscope-reorder -m "not serial"
	$(PY) -m pytest -m serial $(SERIAL_TESTS)

bench: setup
	$(PY) bench/bench_core.py

bench-service: setup
	$(PY) bench/bench_service.py

# requirements.lock (the image's pins) from the tested venv: run after `make test` passes.
lock: setup
	$(PY) deploy/lock.py

clean:
	rm -rf $(VENV) build *.egg-info
