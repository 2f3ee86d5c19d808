# Two entry points: `make run` (the main job) and `make test` (the whole suite).
# Each creates .venv when missing and installs the project into it.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

# DDS stays on loopback for everything started from here; a user opts into
# SUBNET explicitly (run_all --discovery subnet).
export ROS_AUTOMATIC_DISCOVERY_RANGE = LOCALHOST

.PHONY: run test venv reproduce bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[plot,test,fast,study,mujoco]'
	touch $(STAMP)

venv: $(STAMP)

# make run RUN_ARGS="--foxglove" adds run_all options (here: the Foxglove bridge on ws://localhost:8765).
# Each run writes a new out/<command>/<date>_<time>/; out/<command>/latest names the newest.
run: $(STAMP)
	$(PY) -m dualarm_ros.run_all --clock wall --duration 30 $(RUN_ARGS)

reproduce: $(STAMP)
	$(PY) -m dualarm_sim.reproduce --duration 30 --study ablations

bench: $(STAMP)
	$(PY) -m dualarm_sim.bench
	$(PY) -m dualarm_ros.bench --duration 20
	$(PY) -m benchmarks.bench_publish --depth 300
	$(PY) -m benchmarks.bench_publish --depth 1000

# The suite in three parts, all always run (tests/suite.py): the tests marked `wall` (judged
# on a wall-clock graph's timing) one at a time, then the other tests that start ROS nodes
# on every core (pytest-xdist), and the offline tests. As root, the offline part runs beside
# the other two in a cgroup with cpu.idle set and no real-time budget, so it only takes CPU
# they leave; elsewhere everything but the wall tests first, then those, one after the other.
# `pytest` alone runs everything in one process.
test: $(STAMP)
	$(PY) tests/suite.py

clean:
	rm -rf $(VENV) out .pytest_cache
