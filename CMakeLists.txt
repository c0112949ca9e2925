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

catkin_install_python(PROGRAMS
  nodes/fusion_node
  nodes/mocap_sim_node
  nodes/vicon_measurement_node
  nodes/team_view_node
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION}
)

install(DIRECTORY config launch
  DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}
)
