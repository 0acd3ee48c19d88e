# para2body_ros: set-up, run, test, lint and benchmark targets (see README.md).
#
#   make run    create the venv if needed (runtime lock), install the package, run the main job
#   make test   create the venv if needed (development lock), install, lint, run the whole suite
#   make check  the same with the fast tier only (no `system` tests: see test/conftest.py)
#   make lint   ruff, configured to the ament style (ruff.toml)
#   make bench  run every bench/*.py
#
# Two exact locks: requirements.txt (what the executables need at run time) and
# requirements-dev.txt (that plus pytest, ruff, colcon and the ament linters). A venv made for
# `run` is upgraded in place for `test`; when a lock changes, a venv built from it is rebuilt
# from scratch (`python -m venv --clear`), so it holds exactly what the locks say. VENV=... and
# PYTHON=... override where the venv lives and which interpreter creates it.

SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := help

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
RUN_STAMP := $(VENV)/.para2body_ros-requirements.stamp
DEV_STAMP := $(VENV)/.para2body_ros-requirements-dev.stamp
LINT_PATHS = $(wildcard para2body_ros test bench setup.py)

# DDS stays on this machine; tests give each test its own ROS_DOMAIN_ID on top of this.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 42
unexport ROS_LOCALHOST_ONLY
# Keep the source tree free of __pycache__ while testing the installed package (pytest's own
# processes keep their rewritten test modules under the venv: test/conftest.py).
export PYTHONDONTWRITEBYTECODE := 1
export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: help venv install run test check lint bench clean

help:
	@sed -n '3,7p' Makefile

# $(call make_venv,STALE_STAMP): create the venv if it has no python; rebuild it from scratch if
# STALE_STAMP exists (the venv was built from a lock that has changed since).
define make_venv
	@if [ ! -x $(BIN)/python ]; then \
	  echo '== creating $(VENV)'; \
	  $(PYTHON) -m venv $(VENV) || { \
	    echo 'error: "$(PYTHON) -m venv" failed; on Debian/Ubuntu: apt-get install python3-venv' >&2; \
	    exit 1; }; \
	elif [ -e $(1) ]; then \
	  echo '== a lock changed since $(VENV) was built: rebuilding it from scratch'; \
	  $(PYTHON) -m venv --clear $(VENV); \
	fi
endef

$(RUN_STAMP): requirements.txt
	$(call make_venv,$@)
	$(BIN)/python -m pip install -r requirements.txt
	$(BIN)/python -m pip check
	touch $@

# Built on the runtime venv: after a `make run`, `make test` only adds the development tools.
$(DEV_STAMP): $(RUN_STAMP) requirements-dev.txt
	$(call make_venv,$@)
	$(BIN)/python -m pip install -r requirements-dev.txt
	$(BIN)/python -m pip check
	touch $(RUN_STAMP) $@

venv: $(DEV_STAMP)

# A development venv stays one: when a lock changed, it is rebuilt with the development lock.
INSTALL_STAMP := $(if $(wildcard $(DEV_STAMP)),$(DEV_STAMP),$(RUN_STAMP))

# Non-editable: `pip install -e .` installs no data files, so the ament index, share/ and
# lib/para2body_ros/ would be missing. The setuptools build tree is wiped first so that a file
# deleted from the source cannot survive in build/lib.
install: $(INSTALL_STAMP)
	rm -rf build/lib build/bdist.* build/ros_lib_wrappers para2body_ros.egg-info
	$(BIN)/python -m pip install --no-build-isolation --no-deps --force-reinstall --quiet .
	rm -rf build/lib build/bdist.* build/ros_lib_wrappers para2body_ros.egg-info
	@rmdir build 2>/dev/null || true
	@# The flight kernel compiles once per installation, here (numba's cache), not in a node;
	@# -P: the installed package, not this source tree.
	$(BIN)/python -P -c 'from para2body_ros.physics import engine; engine.main()'
	@touch $(INSTALLED)

# `make test` and `make check` reinstall only when something that is installed changed since
# the last install (the package, its data, the docs, setup files, the venv): a reinstall
# rewrites the modules, and numba's cache of the flight kernel with them (a minute to compile).
INSTALLED := $(VENV)/.para2body_ros-installed.stamp
INSTALLED_FROM := $(shell find para2body_ros config doc resource -type f \
  -not -path '*/__pycache__/*' 2>/dev/null) setup.py setup.cfg package.xml README.md

$(INSTALLED): $(INSTALL_STAMP) $(INSTALLED_FROM)
	@$(MAKE) --no-print-directory install

# The main job: sim_node on the default drop (config/sim_node.yaml, real time), recorded to
# runs/<run>/; it exits by itself when the cargo lands (about a minute).
run: install
	$(BIN)/sim_node --ros-args --params-file config/sim_node.yaml -p exit_on_landing:=true

lint: $(DEV_STAMP)
	$(BIN)/ruff check --no-cache $(LINT_PATHS)

# pytest from the repository root via the venv's script: the root is not on sys.path, so the
# tests import the installed package. Exit 5 (nothing collected) is a failure here.
# pytest-xdist: more workers than the two cores, as most tests wait (for DDS discovery, for a
# process to start or answer); tests sharing a session fixture stay on one worker (loadgroup).
# PYTEST_WORKERS=0 runs in one process.
PYTEST_WORKERS ?= 3
XDIST = $(if $(filter 0,$(PYTEST_WORKERS)),,-n $(PYTEST_WORKERS) --dist loadgroup)

# The whole suite in two runs: everything but the `realtime` tests on the workers, then those
# (wall-clock tolerances) in one process with the cores to themselves; both always run.
test: $(DEV_STAMP) $(INSTALLED) lint
	@rc=0; $(BIN)/pytest $(XDIST) -m 'not realtime' --durations=25 || rc=$$?; \
	if [ $$rc -eq 5 ]; then echo 'error: pytest collected no tests' >&2; fi; \
	rt=0; $(BIN)/pytest -m realtime --durations=10 || rt=$$?; \
	if [ $$rt -eq 5 ]; then echo 'error: pytest collected no realtime tests' >&2; fi; \
	if [ $$rc -ne 0 ]; then exit $$rc; fi; \
	exit $$rt

# The fast tier, for development: everything but the `system` tests, with the slowest listed.
check: $(DEV_STAMP) $(INSTALLED) lint
	@rc=0; $(BIN)/pytest $(XDIST) -m 'not system' --durations=15 || rc=$$?; \
	if [ $$rc -eq 5 ]; then echo 'error: pytest collected no tests' >&2; fi; \
	exit $$rc

bench: install
	@shopt -s nullglob; scripts=(bench/*.py); \
	if [ $${#scripts[@]} -eq 0 ]; then echo 'no bench/*.py yet'; exit 0; fi; \
	for script in "$${scripts[@]}"; do echo "== $$script"; $(BIN)/python "$$script"; done

# Only what `make install` may leave behind; a colcon build tree is left alone.
clean:
	rm -rf build/lib build/bdist.* build/ros_lib_wrappers para2body_ros.egg-info
