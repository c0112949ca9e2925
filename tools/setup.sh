#!/usr/bin/env bash
# Idempotent set-up for a fresh Debian 12 machine (or a Jackal with ROS Noetic):
#   1. Debian packages that are missing (ROS 1 from Debian, or from /opt/ros/noetic),
#   2. the project venv: /usr/bin/python3 -m venv --system-site-packages .venv,
#   3. pip-only packages (requirements-pip.txt) and the package itself (editable).
# Never pip-installs empy, genpy, catkin_pkg or rospkg: they come from the system.
set -eo pipefail
cd "$(dirname "$0")/.."

say() { printf '[setup] %s\n' "$*"; }

PY_DEBS=(python3-venv python3-numpy python3-scipy python3-yaml python3-matplotlib
         python3-tqdm python3-pytest build-essential cmake)
ROS_DEBS=(ros-core-dev python3-rospy python3-roslaunch python3-rosbag catkin python3-rostest
          python3-rosunit python3-rosgraph ros-message-generation ros-message-runtime
          ros-std-msgs ros-geometry-msgs ros-visualization-msgs ros-diagnostic-msgs ros-nav-msgs
          python3-std-msgs python3-geometry-msgs python3-visualization-msgs python3-nav-msgs
          python3-diagnostic-msgs python3-diagnostic-updater python3-genpy python3-genmsg rosbash
          catkin-tools catkin-lint)
# Optional, for the multi-host test (network namespaces with packet loss), the live-view test
# (rviz under Xvfb, screenshots with xwd) and the Dask cluster test and `--scheduler` of
# `fgddf montecarlo`/`losssweep` (python3-distributed); those tests skip without them. Installed
# when this runs as root or with sudo, otherwise only named.
TEST_DEBS=(nftables iproute2 rviz xvfb x11-apps python3-distributed)
# On a Jackal (ROS Noetic from packages.ros.org) these ROS packages provide the same:
NOETIC_PKGS=(ros_comm rospy roslaunch rosbag rostest message_generation message_runtime
             std_msgs geometry_msgs visualization_msgs diagnostic_msgs diagnostic_updater nav_msgs)
# and these Ubuntu/packages.ros.org packages `catkin build` (the outer-workspace test) and
# `catkin_lint` (make lint); installed where apt knows them, otherwise the test skips and the
# lint says it did not run
NOETIC_TOOL_DEBS=(python3-catkin-tools python3-catkin-lint)

installed() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"; }

missing=()
for p in "${PY_DEBS[@]}"; do installed "$p" || missing+=("$p"); done
if [ -d /opt/ros/noetic ]; then
  say "ROS Noetic found in /opt/ros/noetic: using it instead of Debian's ROS packages"
  for p in "${NOETIC_PKGS[@]}"; do
    [ -d "/opt/ros/noetic/share/$p" ] || missing+=("ros-noetic-${p//_/-}")
  done
  for p in "${NOETIC_TOOL_DEBS[@]}"; do   # their names differ between distributions: only if apt has them
    if ! installed "$p"; then
      if apt-cache show "$p" >/dev/null 2>&1; then missing+=("$p"); else say "no package $p here: not installing it"; fi
    fi
  done
else
  for p in "${ROS_DEBS[@]}"; do installed "$p" || missing+=("$p"); done
fi

if [ ${#missing[@]} -gt 0 ]; then
  say "installing missing packages: ${missing[*]}"
  if [ "$(id -u)" -eq 0 ]; then SUDO=(); elif command -v sudo >/dev/null; then SUDO=(sudo); else
    echo "[setup] error: packages missing (${missing[*]}) and not root; run as root or install them" >&2
    exit 1
  fi
  "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -q
  "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

optional=()
for p in "${TEST_DEBS[@]}"; do installed "$p" || optional+=("$p"); done
if [ ${#optional[@]} -gt 0 ]; then
  if [ "$(id -u)" -eq 0 ]; then SUDO=(); elif command -v sudo >/dev/null; then SUDO=(sudo); else SUDO=(none); fi
  if [ "${SUDO[*]}" = none ]; then
    say "not installing ${optional[*]} (not root): the multi-host test will skip"
  else   # a failure here only skips that test
    say "installing optional packages: ${optional[*]}"
    "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${optional[@]}" \
      || say "could not install ${optional[*]}: the multi-host test will skip"
  fi
fi

if [ ! -x .venv/bin/python ]; then
  say "creating .venv (/usr/bin/python3 -m venv --system-site-packages)"
  /usr/bin/python3 -m venv --system-site-packages .venv
fi

stamp=.venv/.fgddf-pip-stamp
want=$(cat requirements-pip.txt setup.py | sha1sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ] || ! .venv/bin/python -c "import rosbags, fgddf_ros" 2>/dev/null; then
  say "installing pip-only packages into .venv: $(grep -v '^#' requirements-pip.txt | tr '\n' ' ')"
  .venv/bin/python -m pip install -q --disable-pip-version-check -r requirements-pip.txt
  .venv/bin/python -m pip install -q --disable-pip-version-check --no-build-isolation --no-deps -e .
  echo "$want" > "$stamp"
fi
say "ready ($(.venv/bin/python --version), numpy $(.venv/bin/python -c 'import numpy; print(numpy.__version__)'))"
