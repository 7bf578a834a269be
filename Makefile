# fxval: set-up, tests, reports. `make setup` is implied by the other targets.

PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.fxval-installed
ARGS ?=
# The suite on every core (pytest-xdist), at most 4 workers: each may hold a few GB of renders; the slowest
# tests listed at the end, where the suite's time goes.
PYTEST_ARGS ?= -n auto --maxprocesses=4 --durations=30

.PHONY: setup report test bench clean distclean

setup: $(STAMP)

$(STAMP): pyproject.toml setup.py scripts/setup-system.sh
	scripts/setup-system.sh
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install -e '.[test]'
	touch $@

report: setup
	$(VENV)/bin/fxval run --out reports/latest $(ARGS)

test: setup
	$(VENV)/bin/pytest $(PYTEST_ARGS)

bench: setup
	$(VENV)/bin/python benchmarks/bench_run.py $(ARGS)

clean:
	rm -rf reports/latest build dist *.egg-info src/*.egg-info

distclean: clean
	rm -rf $(VENV)
