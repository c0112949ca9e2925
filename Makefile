# fgddf_ros: the two commands of the README (`make demo`, `make test`) install what is
# missing themselves (tools/setup.sh), then build the catkin workspace.
SHELL := /bin/bash
PY := .venv/bin/python
DEVEL := catkin_ws/devel/setup.bash
# source the workspace (set -u must stay off: ROS setup scripts use unset variables)
ROSENV := source $(DEVEL) >/dev/null 2>&1;
PYTEST_ARGS ?=

.PHONY: setup build test demo bench lint clean

setup:
	@tools/setup.sh

build: setup
	@tools/build.sh

lint: setup
	@.venv/bin/vermin -q -t=3.8- --no-tips --violations --eval-annotations fgddf_ros nodes tests && echo "[lint] vermin: Python 3.8 compatible"

test: build lint
	@$(ROSENV) $(PY) -m pytest -W ignore::DeprecationWarning $(PYTEST_ARGS) tests

demo: build
	@$(ROSENV) $(PY) -m fgddf_ros.demo $(DEMO_ARGS)

bench: build
	@$(PY) -m fgddf_ros.bench $(BENCH_ARGS)

clean:
	rm -rf catkin_ws/build catkin_ws/devel catkin_ws/src/CMakeLists.txt .pytest_cache out
