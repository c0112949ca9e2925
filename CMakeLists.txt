cmake_minimum_required(VERSION 3.0.2)
project(fgddf_ros)

find_package(catkin REQUIRED)

# The importable Python package fgddf_ros/ (engine, scenarios, ROS adapters).
catkin_python_setup()

catkin_package()

install(DIRECTORY config launch
  DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}
)
