<launch>
  <!-- The hardware experiment on one machine: motion-capture simulator, both robots, and a
       bag of every input, output and inter-robot topic.
       roslaunch fgddf_ros experiment.launch start_time:=T rule:=hs_cf success_prob:=1.0 bag:=/path/run.bag -->
  <arg name="config" default="$(find fgddf_ros)/config/hardware_2r5t.yaml"/>
  <arg name="rule" default="hs_cf"/>
  <arg name="conservative" default="conditional"/>
  <arg name="success_prob" default="1.0"/>
  <arg name="seed" default="0"/>
  <arg name="start_time" doc="ROS time [s] of step 0 for every node (the demo passes now + a few s)"/>
  <arg name="duration" default="20.0" doc="simulated motion-capture duration [s]"/>
  <arg name="bag" default="$(find fgddf_ros)/bags/experiment.bag" doc="output bag"/>
  <arg name="record" default="true"/>
  <arg name="output" default="log"/>
  <arg name="team_key_file" default="" doc="team key file (HMAC of fusion messages and acks); empty: none"/>
  <arg name="check_publisher" default="true"/>
  <arg name="rviz" default="false" doc="true: the team view in rviz (team_view.launch)"/>
  <include if="$(arg rviz)" file="$(find fgddf_ros)/launch/team_view.launch">
    <arg name="config" value="$(arg config)"/> <arg name="output" value="$(arg output)"/>
  </include>

  <node pkg="fgddf_ros" type="mocap_sim_node" name="mocap_sim" output="$(arg output)">
    <param name="scenario" value="$(arg config)"/>
    <param name="seed" type="int" value="$(arg seed)"/>
    <param name="start_time" type="double" value="$(arg start_time)"/>
    <param name="duration" type="double" value="$(arg duration)"/>
  </node>
  <include file="$(find fgddf_ros)/launch/robot.launch">
    <arg name="robot" value="robot1"/> <arg name="config" value="$(arg config)"/>
    <arg name="rule" value="$(arg rule)"/> <arg name="conservative" value="$(arg conservative)"/>
    <arg name="success_prob" value="$(arg success_prob)"/> <arg name="seed" value="$(arg seed)"/>
    <arg name="start_time" value="$(arg start_time)"/> <arg name="output" value="$(arg output)"/>
    <arg name="team_key_file" value="$(arg team_key_file)"/> <arg name="check_publisher" value="$(arg check_publisher)"/>
  </include>
  <include file="$(find fgddf_ros)/launch/robot.launch">
    <arg name="robot" value="robot2"/> <arg name="config" value="$(arg config)"/>
    <arg name="rule" value="$(arg rule)"/> <arg name="conservative" value="$(arg conservative)"/>
    <arg name="success_prob" value="$(arg success_prob)"/> <arg name="seed" value="$(arg seed)"/>
    <arg name="start_time" value="$(arg start_time)"/> <arg name="output" value="$(arg output)"/>
    <arg name="team_key_file" value="$(arg team_key_file)"/> <arg name="check_publisher" value="$(arg check_publisher)"/>
  </include>
  <!-- topics by name (what `fgddf experiment` records for hardware_2r5t, ros/launchgen.record_topics):
       the recorder subscribes at once, so whatever a node publishes once connected is in the bag even
       when the nodes start slowly; a pattern (-e) is only matched when the recorder next polls the
       master (each second), and lost the first steps on a slow machine -->
  <arg name="record_topics" default="/robot1/measurements /robot1/estimate /robot1/estimate_local /robot1/settings /robot1/fusion/to_robot2 /robot1/fusion/ack_to_robot2 /robot2/measurements /robot2/estimate /robot2/estimate_local /robot2/settings /robot2/fusion/to_robot1 /robot2/fusion/ack_to_robot1 /vrpn_client_node/target1/pose /vrpn_client_node/target2/pose /vrpn_client_node/target3/pose /vrpn_client_node/target4/pose /vrpn_client_node/target5/pose /vrpn_client_node/jackal1/pose /vrpn_client_node/jackal2/pose /diagnostics"
       doc="topics to record (default: the two-robot hardware scenario's)"/>
  <node if="$(arg record)" pkg="rosbag" type="record" name="record" output="$(arg output)"
        args="--lz4 -O $(arg bag) $(arg record_topics)"/>
</launch>
