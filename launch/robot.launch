<launch>
  <!-- One robot (one Jackal): fusion node + Vicon measurement node in the robot's namespace.
       roslaunch fgddf_ros robot.launch robot:=robot1 config:=... rule:=hs_cf success_prob:=1.0 start_time:=T -->
  <arg name="robot" doc="robot name in the scenario; the nodes run in namespace /ROBOT"/>
  <arg name="config" default="$(find fgddf_ros)/config/hardware_2r5t.yaml" doc="scenario YAML"/>
  <arg name="rule" default="" doc="hs_cf | hs_ci | hs_ici | naive | isolated (empty: the scenario's fusion.rule)"/>
  <arg name="conservative" default="" doc="conditional | uniform | none (empty: the scenario's)"/>
  <arg name="success_prob" default="-1" doc="probability a received fusion message is kept (-1: the scenario's)"/>
  <arg name="seed" default="0" doc="seeds message drops and synthetic measurement noise"/>
  <arg name="start_time" default="0" doc="ROS time [s] of step 0, the same on every robot (0: next multiple of dt)"/>
  <arg name="use_sim_time" default="false" doc="true: run on /clock (rosbag play --clock); then set it on every robot"/>
  <arg name="max_catchup" default="30.0" doc="largest clock gap [s] the node catches up; a start time further back is an error"/>
  <arg name="team_key_file" default="" doc="path of the team key file (HMAC of every fusion message and ack); empty: none"/>
  <arg name="check_publisher" default="true" doc="accept robot R's messages only from node /R/fusion"/>
  <arg name="vicon" default="true" doc="run the Vicon measurement node"/>
  <arg name="vicon_prefix" default="/vrpn_client_node" doc="vrpn_client_ros topic prefix"/>
  <arg name="latency" default="-1" doc="seconds after a step's time at which it is processed (-1: 0.3 dt); more than the robot's clock is ahead of the sensors' stamps"/>
  <arg name="late_margin" default="0.0" doc="seconds before the next step at which a step's fusion window closes"/>
  <arg name="sensor_min_period" default="-1" doc="seconds: the Vicon node sends a sensor's measurements at least this far apart, and the fusion node processes a step early once each sensor sent one stamped within this of the step's time (-1: 0.5 dt; 0: no rate limit, never early)"/>
  <arg name="min_period" default="-1" doc="deprecated: the former name of sensor_min_period (passed on as the nodes' ~min_period, which they read with a warning)"/>
  <arg name="clock_offset" default="0.0" doc="seconds added to every ROS time the fusion node reads (emulates a robot's clock offset)"/>
  <arg name="control_source" default="odometry" doc="robots whose pose takes a control (nonlinear scenarios): odometry (nav_msgs/Odometry on odom_topic) or twist (geometry_msgs/Twist commands on cmd_vel_topic)"/>
  <arg name="odom_topic" default="odom" doc="the robot's odometry, relative to /ROBOT (on a Jackal: /odometry/filtered from robot_localization, or the velocity controller's odom)"/>
  <arg name="cmd_vel_topic" default="cmd_vel" doc="velocity commands (control_source:=twist), relative to /ROBOT"/>
  <arg name="output" default="screen"/>

  <!-- set only when true, so that a replay.launch on the same master is not overridden -->
  <param if="$(arg use_sim_time)" name="/use_sim_time" value="true"/>
  <group ns="$(arg robot)">
    <!-- clear_params: private parameters outlive a node on the master; a relaunch with fewer
         arguments must not inherit the previous run's rule or success probability -->
    <node pkg="fgddf_ros" type="fusion_node" name="fusion" output="$(arg output)" clear_params="true">
      <param name="scenario" value="$(arg config)"/>
      <param name="robot" value="$(arg robot)"/>
      <param name="rule" value="$(arg rule)" if="$(eval arg('rule') != '')"/>
      <param name="conservative" value="$(arg conservative)" if="$(eval arg('conservative') != '')"/>
      <param name="success_prob" type="double" value="$(arg success_prob)" if="$(eval float(arg('success_prob')) != -1)"/>
      <param name="seed" type="int" value="$(arg seed)"/>
      <param name="start_time" type="double" value="$(arg start_time)"/>
      <param name="max_catchup" type="double" value="$(arg max_catchup)"/>
      <param name="team_key_file" value="$(arg team_key_file)"/>
      <param name="check_publisher" type="bool" value="$(arg check_publisher)"/>
      <param name="clock_offset" type="double" value="$(arg clock_offset)"/>
      <param name="latency" type="double" value="$(arg latency)" if="$(eval float(arg('latency')) != -1)"/>
      <param name="late_margin" type="double" value="$(arg late_margin)"/>
      <param name="sensor_min_period" type="double" value="$(arg sensor_min_period)" if="$(eval float(arg('sensor_min_period')) != -1)"/>
      <param name="min_period" type="double" value="$(arg min_period)" if="$(eval float(arg('min_period')) != -1)"/>
      <param name="control_source" value="$(arg control_source)"/>
      <param name="odom_topic" value="$(arg odom_topic)"/>
      <param name="cmd_vel_topic" value="$(arg cmd_vel_topic)"/>
      <param name="twist_prefix" value="$(arg vicon_prefix)"/>
    </node>
    <node if="$(arg vicon)" pkg="fgddf_ros" type="vicon_measurement_node" name="vicon" output="$(arg output)"
          clear_params="true">
      <param name="scenario" value="$(arg config)"/>
      <param name="robot" value="$(arg robot)"/>
      <param name="seed" type="int" value="$(arg seed)"/>
      <param name="topic_prefix" value="$(arg vicon_prefix)"/>
      <param name="sensor_min_period" type="double" value="$(arg sensor_min_period)" if="$(eval float(arg('sensor_min_period')) != -1)"/>
      <param name="min_period" type="double" value="$(arg min_period)" if="$(eval float(arg('min_period')) != -1)"/>
    </node>
  </group>
</launch>
