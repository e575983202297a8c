# arm2dof developer entry points. Needs only python3 (with venv) and make.
# The dependency lists live in setup.py (extras: ros, dev); the pins in constraints.txt.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
# (pip byte-compiles at install: with PYTHONDONTWRITEBYTECODE set, as on CI machines, nothing
# else would, and every node start would compile its imports again.)
PIP    := $(BIN)/python -m pip install -q -c constraints.txt --build-constraint constraints.txt
SRC    := $(shell find arm2dof_control arm2dof_sim -name '*.py') setup.py setup.cfg package.xml \
          $(wildcard config/*.yaml) $(wildcard config/*.eds) $(wildcard config/scenarios/*/*.yaml) \
          $(wildcard config/foxglove/*.json) $(wildcard config/plotjuggler/*.xml) \
          $(wildcard launch/*.py) $(wildcard urdf/*) resource/arm2dof
export AMENT_PREFIX_PATH ?= $(abspath $(VENV))
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: help venv install run-env demo test lint typecheck pytest bench lock clean

help:
	@echo "make demo   - set up .venv with what running needs, run SMC vs NISMC vs HNISMC"
	@echo "make test   - set up .venv with the dev tools too, then ruff, mypy and the whole pytest suite"
	@echo "make bench  - run every benchmark under bench/ (writes bench/results/*.json)"

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q -c constraints.txt pip

# What running needs (make demo): the package and its [ros] extra. pip reinstalls the
# package itself every time (a local directory), so this also follows every source change.
$(BIN)/.run: $(BIN)/python constraints.txt $(SRC)
	$(PIP) '.[ros]'
	touch $@

# The dev tools on top (make test, make bench); a venv with them serves `make demo` too.
$(BIN)/.dev: $(BIN)/python constraints.txt $(SRC)
	$(PIP) '.[ros,dev]'
	touch $@ $(BIN)/.run

# Compile the installed copy's numba simulator kernel once per venv, one line saying so (the
# console scripts run that copy; later starts load it from numba's cache in under a second).
# Every ROS mode of the demo needs only this kernel; the offline engine's compiled tick (20 s
# more) is compiled here for an offline demo and `make install`, else by its first use.
$(BIN)/.kernel: $(BIN)/.run
	@cd / && $(abspath $(BIN))/python -c "from arm2dof_sim import kernel; print(kernel.warm_up_report())"
	@touch $@

$(BIN)/.tick: $(BIN)/.kernel
	@cd / && $(abspath $(BIN))/python -c "from arm2dof_sim.offline import tick; print(tick.warm_up_report())"
	@touch $@

run-env: $(BIN)/.run $(BIN)/.kernel

venv: $(BIN)/.dev

install: venv $(BIN)/.tick

demo: run-env $(if $(findstring offline,$(DEMO_ARGS)),$(BIN)/.tick)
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
	/tmp/arm2dof-lock/bin/pip install -q '.[ros,dev]'
	/tmp/arm2dof-lock/bin/pip freeze | grep -v '^arm2dof' > constraints.txt
	/tmp/arm2dof-lock/bin/pip list --format=freeze | grep -E '^(pip|setuptools|wheel)==' >> constraints.txt

clean:
	rm -rf build install log .mypy_cache .ruff_cache .pytest_cache *.egg-info
