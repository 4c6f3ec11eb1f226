# The two commands of the README: `make demo` and `make test`. Both set everything up from
# nothing: a .venv with the pinned wheels (ROS 2 Kilted from PyPI, torch CPU), then a colcon
# build into install/ (the layout a ROS 2 distro gets).
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
REQS := requirements.txt requirements-dev.txt
STAMP := $(VENV)/.installed-$(shell cat $(REQS) | sha1sum | cut -c1-12)
# The ament index of the wheels lives in the venv; colcon's setup.bash adds install/.
export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export PYTHONDONTWRITEBYTECODE := 1
ENV := source $(VENV)/bin/activate && source install/setup.bash
DEMO_ARGS ?= --scenario pattern1 --episodes 3

.PHONY: all venv build test test-core test-ros demo baselines bench lint clean

all: test

$(STAMP): $(REQS) scripts/fix_rosidl_cmake.py
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements-dev.txt
	@# msg/ is built by CMake + a C compiler; without a system CMake take the PyPI one.
	@command -v cmake >/dev/null || $(PY) -m pip install --quiet --disable-pip-version-check cmake==4.5.1
	@command -v cc >/dev/null || { echo 'a C compiler (cc) is needed to build msg/' >&2; exit 1; }
	$(PY) scripts/fix_rosidl_cmake.py $(VENV)
	@rm -f $(VENV)/.installed-* && touch $@

venv: $(STAMP)

install/setup.bash: $(STAMP) CMakeLists.txt package.xml $(shell find sfda_ros msg config launch models -type f -not -name '*.pyc' 2>/dev/null)
	@# a build/ left by the earlier ament_python layout has no CMake cache: start it afresh
	@test ! -d build/sfda_ros -o -f build/sfda_ros/CMakeCache.txt || rm -rf build/sfda_ros install/sfda_ros
	source $(VENV)/bin/activate && colcon build --base-paths . --event-handlers console_cohesion- summary- 2>&1 | grep -v -e 'byte-compiling is disabled' -e '^$$' || true
	@test -x install/sfda_ros/lib/sfda_ros/sim || { echo 'colcon build failed: see log/latest_build' >&2; exit 1; }
	@touch $@

build: install/setup.bash

test: build
	$(ENV) && $(PY) -m pytest test -q -p no:cacheprovider

test-core: venv
	$(PY) -m pytest test/core -q -p no:cacheprovider

test-ros: build
	$(ENV) && $(PY) -m pytest test/ros test/install -q -p no:cacheprovider

demo: build
	$(ENV) && install/sfda_ros/lib/sfda_ros/bringup $(DEMO_ARGS)

baselines: build
	$(ENV) && install/sfda_ros/lib/sfda_ros/baselines --episodes 20 --out docs/BASELINES.md

bench: build
	$(ENV) && $(PY) benchmarks/bench_game.py && $(PY) benchmarks/bench_learner.py && $(PY) benchmarks/bench_ros.py && $(PY) benchmarks/bench_fleet.py

lint: venv
	$(PY) -m flake8 sfda_ros test benchmarks launch setup.py

clean:
	rm -rf build install log
