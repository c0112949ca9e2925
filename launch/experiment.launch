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
  <!-- a pattern: the recorder finds the topics when it next polls the master (each second), so give
       the nodes a few seconds before start_time; `fgddf experiment` names every topic instead -->
  <node if="$(arg record)" pkg="rosbag" type="record" name="record" output="$(arg output)"
        args="--lz4 -O $(arg bag) -e '/vrpn_client_node/.*|/robot[0-9]+/.*|/diagnostics'"/>
</launch>
