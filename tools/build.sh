#!/usr/bin/env bash
# Build the repository's own catkin workspace: catkin_ws/ (devel/ and build/; `source
# catkin_ws/devel/setup.bash`). Its source space is build/.catkin_src, whose fgddf_ros/ links
# to this repository's parts. It lies under build/ and a dot directory, and the workspace
# makes no devel-space copies of the nodes (FGDDF_ROS_NO_DEVEL_RELAYS), so that when this
# repository is itself cloned into another workspace (~/ws/src/fgddf_ros), roslaunch
# (which skips dot directories) and rosrun (which skips <package>/build/) find every launch
# file and node of the package once (docs/ros.md, "Workspaces").
set -eo pipefail
cd "$(dirname "$0")/.."
root=$PWD
[ -f /opt/ros/noetic/setup.bash ] && source /opt/ros/noetic/setup.bash
src=build/.catkin_src
mkdir -p "$src/fgddf_ros"
for part in CMakeLists.txt package.xml setup.py fgddf_ros msg nodes launch config bags; do
  ln -sfn "../../../$part" "$src/fgddf_ros/$part"
done
if [ ! -e "$src/CMakeLists.txt" ]; then
  (cd "$src" && catkin_init_workspace >/dev/null)
fi
# a workspace built with another source space (the former catkin_ws/src layout, or another clone)
cache=catkin_ws/build/CMakeCache.txt
if [ -f "$cache" ] && ! grep -qx "CMAKE_HOME_DIRECTORY:INTERNAL=$root/$src" "$cache"; then
  echo "[build] catkin_ws/ was built from another source space: rebuilding it from $src"
  rm -rf catkin_ws/build catkin_ws/devel
fi
if [ -d catkin_ws/src ] && [ ! -e catkin_ws/src/fgddf_ros ]; then   # the former layout's toplevel link
  rm -f catkin_ws/src/CMakeLists.txt && rmdir catkin_ws/src 2>/dev/null || true
fi
log=catkin_ws/build/catkin_make.log
mkdir -p catkin_ws/build
if ! (cd catkin_ws && PATH=/usr/bin:$PATH catkin_make --source "$root/$src" -DPYTHON_EXECUTABLE=/usr/bin/python3 \
        -DFGDDF_ROS_NO_DEVEL_RELAYS=ON) >"$log" 2>&1; then
  tail -40 "$log" >&2
  echo "[build] catkin_make failed; full log in $log" >&2
  exit 1
fi
echo "[build] catkin workspace built (catkin_ws/devel; source space $src)"
