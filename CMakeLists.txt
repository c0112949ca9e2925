cmake_minimum_required(VERSION 3.0.2)
project(fgddf_ros)

find_package(catkin REQUIRED COMPONENTS geometry_msgs message_generation std_msgs)

# The importable Python package fgddf_ros/ (engine, scenarios, ROS adapters).
catkin_python_setup()

add_message_files(FILES
  Estimate.msg
  FusionAck.msg
  FusionMessage.msg
  Measurement.msg
)
generate_messages(DEPENDENCIES geometry_msgs std_msgs)

catkin_package(CATKIN_DEPENDS geometry_msgs message_runtime std_msgs)

set(FGDDF_NODES
  nodes/fusion_node
  nodes/mocap_sim_node
  nodes/team_view_node
  nodes/vicon_measurement_node
)
# ON in the repository's own workspace (tools/build.sh): no devel-space copies of the nodes,
# which rosrun would find a second time below the package when this repository is also
# cloned into another workspace; there the nodes run from nodes/ (docs/ros.md, "Workspaces").
option(FGDDF_ROS_NO_DEVEL_RELAYS "install the nodes without devel-space relays" OFF)
if(FGDDF_ROS_NO_DEVEL_RELAYS)
  install(PROGRAMS ${FGDDF_NODES} DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
else()
  catkin_install_python(PROGRAMS ${FGDDF_NODES} DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
endif()

install(DIRECTORY config launch
  DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}
)

# tools/*.sh set up and build a clone of the repository (make setup, make build) and re-record
# bags/; they are not programs of the installed package.
#catkin_lint: ignore uninstalled_script
