#!/usr/bin/env bash
# Build the catkin workspace catkin_ws/ (its src/ links to the repository root).
set -eo pipefail
cd "$(dirname "$0")/../catkin_ws"
[ -f /opt/ros/noetic/setup.bash ] && source /opt/ros/noetic/setup.bash
if [ ! -e src/CMakeLists.txt ]; then
  (cd src && catkin_init_workspace >/dev/null)
fi
log=build/catkin_make.log
mkdir -p build
if ! PATH=/usr/bin:$PATH catkin_make -DPYTHON_EXECUTABLE=/usr/bin/python3 >"$log" 2>&1; then
  tail -40 "$log" >&2
  echo "[build] catkin_make failed; full log in catkin_ws/$log" >&2
  exit 1
fi
echo "[build] catkin workspace built (catkin_ws/devel)"
