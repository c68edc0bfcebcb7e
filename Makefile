# The two quick-start commands: `make run` (service) and `make test` (whole suite).
# Each sets up its own virtual environment on a fresh machine.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
HOST ?= 127.0.0.1
PORT ?= 8000
WORKERS ?= 2

.PHONY: setup run test bench bench-service clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

setup: $(VENV)/.installed

run: setup
	$(VENV)/bin/citrus-planner serve --host $(HOST) --port $(PORT) --workers $(WORKERS)

test: setup
	$(PY) -m pytest

bench: setup
	$(PY) bench/bench_core.py

bench-service: setup
	$(PY) bench/bench_service.py

clean:
	rm -rf $(VENV) build *.egg-info
