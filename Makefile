# fgddf_ros: the two commands of the README (`make demo`, `make test`) install what is
# missing themselves (tools/setup.sh), then build the catkin workspace.
SHELL := /bin/bash
PY := .venv/bin/python
DEVEL := catkin_ws/devel/setup.bash
# source the workspace (set -u must stay off: ROS setup scripts use unset variables)
ROSENV := source $(DEVEL) >/dev/null 2>&1;
PYTEST_ARGS ?=

.PHONY: setup build test test-noetic test-debian demo bench lint clean

setup:
	@tools/setup.sh

build: setup
	@tools/build.sh

# catkin_lint (Debian's catkin-lint, Noetic's python3-catkin-lint): warnings fail; without rosdep it
# checks no dependency names (its two lines about that are dropped)
lint: setup
	@.venv/bin/vermin -q -t=3.8- --no-tips --violations --eval-annotations fgddf_ros nodes tests && echo "[lint] vermin: Python 3.8 compatible"
	@if command -v catkin_lint >/dev/null; then \
	  catkin_lint --strict -W1 --offline -q . 2>&1 | grep -v -e 'cannot load rosdep' -e 'unknown dependencies will be ignored'; \
	  st=$${PIPESTATUS[0]}; [ $$st -eq 0 ] || { echo "[lint] catkin_lint: problems above" >&2; exit $$st; }; \
	  echo "[lint] catkin_lint: no problems"; \
	else echo "[lint] catkin_lint skipped: not installed (tools/setup.sh installs catkin-lint)"; fi

# `make test`: the Noetic-stack run (tests that need no ROS, on Python 3.8 / numpy 1.17 /
# scipy 1.3 / rosbags 0.9), then every test on this machine's stack with ROS; fails if either
# fails. pytest's summary line of the full run comes last.
test: build lint
	@st=0; $(MAKE) --no-print-directory test-noetic || st=$$?; \
	$(MAKE) --no-print-directory test-debian || st=$$?; exit $$st

test-debian:
	@$(ROSENV) FGDDF_REQUIRE_ROS=1 $(PY) -m pytest -W ignore::DeprecationWarning $(PYTEST_ARGS) tests

# the Jackal's stack (requirements-noetic.txt) in .venv-noetic, from any Python 3.8 on the machine
test-noetic:
	@rc=0; tools/setup_noetic.sh || rc=$$?; \
	if [ $$rc -eq 3 ]; then echo "[noetic] skipped: no Python 3.8 (python3.8 on PATH or pyenv) on this machine"; \
	elif [ $$rc -ne 0 ]; then exit $$rc; \
	else start=$$(date +%s); \
	  (cd tests && env -u ROS_MASTER_URI -u ROS_PACKAGE_PATH -u PYTHONPATH ../.venv-noetic/bin/python -m pytest \
	    -p no:cacheprovider -q -W ignore::DeprecationWarning $(PYTEST_ARGS) .) || exit $$?; \
	  echo "[noetic] Noetic-stack tests took $$(( $$(date +%s) - start )) s"; fi

demo: build
	@$(ROSENV) $(PY) -m fgddf_ros.programs.demo $(DEMO_ARGS)

# `make bench BENCH_ARGS="--against REV"`: this tree against revision REV in one run (ratios)
bench: build
	@$(PY) -m fgddf_ros.programs.bench $(BENCH_ARGS)

clean:
	rm -rf build catkin_ws/build catkin_ws/devel catkin_ws/install .pytest_cache out
