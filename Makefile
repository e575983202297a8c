# arm2dof developer entry points. Needs only python3 (with venv) and make.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
SRC    := $(shell find arm2dof_control arm2dof_sim -name '*.py') setup.py setup.cfg package.xml \
          $(wildcard config/*.yaml) $(wildcard launch/*.py)
export AMENT_PREFIX_PATH ?= $(abspath $(VENV))
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: help venv install demo test lint typecheck pytest bench lock clean

help:
	@echo "make demo   - set up .venv and run SMC vs NISMC vs HNISMC (bags + report)"
	@echo "make test   - set up .venv, then ruff, mypy and the whole pytest suite"
	@echo "make bench  - run every benchmark under bench/ (writes bench/results/*.json)"

$(BIN)/.deps: constraints.txt requirements.txt requirements-dev.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q -c constraints.txt pip
	$(BIN)/python -m pip install -q -c constraints.txt -r requirements-dev.txt
	touch $@

venv: $(BIN)/.deps

$(BIN)/.installed: $(BIN)/.deps $(SRC)
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation --force-reinstall .
	@# Compile the numba simulator kernel once (source tree and installed copy) so the first
	@# sim start does not pay it.
	$(BIN)/python -c "from arm2dof_sim.simulator import fast_kernel; fast_kernel()"
	cd / && $(abspath $(BIN))/python -c "from arm2dof_sim.simulator import fast_kernel; fast_kernel()"
	touch $@

install: $(BIN)/.installed

demo: install
	$(BIN)/arm2dof demo $(DEMO_ARGS)

lint: venv
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: venv
	$(BIN)/mypy

pytest: install
	$(BIN)/python -m pytest $(PYTEST_ARGS)

test: lint typecheck pytest

bench: install
	$(BIN)/python bench/run_all.py $(BENCH_ARGS)

lock:
	rm -rf /tmp/arm2dof-lock && $(PYTHON) -m venv /tmp/arm2dof-lock
	/tmp/arm2dof-lock/bin/pip install -q -r requirements-dev.txt
	/tmp/arm2dof-lock/bin/pip freeze | grep -v '^arm2dof' > constraints.txt
	/tmp/arm2dof-lock/bin/pip list --format=freeze | grep -E '^(pip|setuptools|wheel)==' >> constraints.txt

clean:
	rm -rf build install log .mypy_cache .ruff_cache .pytest_cache *.egg-info
