# Two commands a new user types: `make test` and `make demo`. Everything else follows.
SHELL := /bin/bash
.SHELLFLAGS := -e -o pipefail -c
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PIP := $(BIN)/pip install --disable-pip-version-check --quiet
COLCON := $(BIN)/colcon --log-base log
# Sourcing the venv and the colcon install gives the same environment `ros2 run` would see.
ROS_ENV := source $(BIN)/activate && source install/setup.bash
SOURCES := $(shell find cfs_planner config maps resource -type f ! -name '*.pyc' ! -path '*/__pycache__/*') \
	package.xml setup.py setup.cfg

.PHONY: all setup build test demo bench lint clean mutants

all: test

$(STAMP): requirements.txt requirements-test.txt constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@# The venv's share/ holds package.xml files of its own: keep colcon and the linters out.
	@touch $(VENV)/COLCON_IGNORE $(VENV)/AMENT_IGNORE
	@echo "Installing pinned dependencies into $(VENV) (first run only)..."
	@# This machine's pip config names local indexes that may be absent: hide only those warnings.
	$(PIP) -r requirements-test.txt -c constraints.txt 2> >(grep -v "^WARNING: Location 'file:" >&2)
	@touch $@

setup: $(STAMP)

install/.built: $(STAMP) $(SOURCES)
	source $(BIN)/activate && $(COLCON) build --paths . --merge-install \
		--build-base build --install-base install \
		--event-handlers console_direct-
	@touch $@

build: install/.built

test: install/.built
	$(ROS_ENV) && python -m pytest

clean:
	rm -rf build install log out bench-out mutants-out .pytest_cache .hypothesis

# The demo: the installed planner_node and scenario_publisher as two processes (see README).
demo: install/.built
	$(ROS_ENV) && python -m cfs_planner.ros.demo

# The benchmark lives in its own environment (its baselines pin numpy<2); see README.
BENCH_VENV := .venv-bench
BENCH_STAMP := $(BENCH_VENV)/.installed
$(BENCH_STAMP): requirements.txt requirements-test.txt requirements-bench.txt constraints.txt
	@test -x $(BENCH_VENV)/bin/python || $(PYTHON) -m venv $(BENCH_VENV)
	@touch $(BENCH_VENV)/COLCON_IGNORE $(BENCH_VENV)/AMENT_IGNORE
	@echo "Installing the benchmark environment into $(BENCH_VENV) (first run only)..."
	$(BENCH_VENV)/bin/pip install --disable-pip-version-check --quiet -r requirements-test.txt \
		-r requirements-bench.txt -c constraints.txt 2> >(grep -v "^WARNING: Location 'file:" >&2)
	@touch $@
# OMPL's Python bindings report nanobind reference leaks at exit: hide only those lines.
NANOBIND_LEAKS := '^(nanobind: |See https://nanobind| - leaked | - \.\.\. skipped remainder)'
bench: install/.built $(BENCH_STAMP)
	source $(BENCH_VENV)/bin/activate && source install/setup.bash && \
		python -m cfs_planner bench --out bench-out $(BENCH_ARGS) \
		2> >(grep --line-buffered -v -E $(NANOBIND_LEAKS) >&2)

# Mutation testing of the safety-critical code (not in CI; minutes per module): each entry is
# MODULE[#FUNCTION,...]=TEST_FILE[,...], the tests that must kill its mutants. Reports, one
# per module with every surviving mutant's diff, and summary.md land in mutants-out/.
# cosmic-ray lives in its own environment; the tests run in the test environment.
MUTANTS ?= \
	cfs_planner/core/collision.py=test/core/test_collision.py \
	cfs_planner/core/scene.py=test/core/test_scene.py,test/core/test_scene_file.py \
	cfs_planner/core/planner.py\#Planner.plan,_Loop._iterate,_Loop._ok,_Loop._finish=test/core/test_planner.py,test/core/test_reliability_core.py \
	cfs_planner/ros/world.py=test/ros/test_world.py
MUTANTS_VENV := .venv-mutants
MUTANTS_STAMP := $(MUTANTS_VENV)/.installed
$(MUTANTS_STAMP): requirements-mutants.txt
	@test -x $(MUTANTS_VENV)/bin/python || $(PYTHON) -m venv $(MUTANTS_VENV)
	@touch $(MUTANTS_VENV)/COLCON_IGNORE $(MUTANTS_VENV)/AMENT_IGNORE
	@echo "Installing cosmic-ray into $(MUTANTS_VENV) (first run only)..."
	$(MUTANTS_VENV)/bin/pip install --disable-pip-version-check --quiet \
		-r requirements-mutants.txt 2> >(grep -v "^WARNING: Location 'file:" >&2)
	@touch $@
# The ROS environment too, for node modules' tests; the copy's own package comes first.
mutants: install/.built $(MUTANTS_STAMP)
	$(ROS_ENV) && $(MUTANTS_VENV)/bin/python tools/mutants.py --python $(BIN)/python \
		--out mutants-out $(MUTANTS)
