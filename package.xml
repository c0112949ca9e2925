<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fgddf_ros</name>
  <version>0.1.0</version>
  <description>
    Heterogeneous factor-graph decentralized data fusion (HS-CF and HS-CI) for teams of
    ROS 1 robots: each robot estimates its own subset of the world and fuses only the
    variables it shares with each neighbour, over lossy links.
  </description>
  <maintainer email="fgddf@example.org">fgddf_ros maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>
  <buildtool_depend condition="$ROS_PYTHON_VERSION == 3">python3-setuptools</buildtool_depend>

  <build_depend>message_generation</build_depend>

  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>

  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>diagnostic_updater</exec_depend>
  <exec_depend>message_runtime</exec_depend>
  <!-- the robots' odometry (nav_msgs/Odometry on /<robot>/odom): the fusion node's control input, the simulator's output -->
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend condition="$ROS_PYTHON_VERSION == 3">python3-matplotlib</exec_depend>
  <exec_depend condition="$ROS_PYTHON_VERSION == 3">python3-numpy</exec_depend>
  <exec_depend condition="$ROS_PYTHON_VERSION == 3">python3-scipy</exec_depend>
  <exec_depend condition="$ROS_PYTHON_VERSION == 3">python3-yaml</exec_depend>
  <exec_depend>rosbag</exec_depend>
  <!-- launch/team_view.launch (rviz:=true); the robots themselves need no display -->
  <exec_depend>rviz</exec_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>

  <test_depend condition="$ROS_PYTHON_VERSION == 3">python3-pytest</test_depend>
  <test_depend>rostest</test_depend>
</package>
