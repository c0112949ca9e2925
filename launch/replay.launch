<launch>
  <!-- Replay a recorded bag on simulated time (rosbag play clock) for inspection in rviz or
       for live nodes: roslaunch fgddf_ros replay.launch bag:=/path/run.bag rate:=1.0
       topics:="/robot1/measurements" plays only those topics. -->
  <arg name="bag" doc="bag to play"/>
  <arg name="rate" default="1.0"/>
  <arg name="loop" default="false"/>
  <arg name="topics" default="" doc="space-separated topics to play (default: all)"/>
  <arg name="delay" default="0" doc="seconds to wait before playing (lets nodes subscribe)"/>
  <arg name="loop_opt" value="$(eval '--loop' if arg('loop') else '')"/>
  <arg name="topics_opt" value="$(eval '--topics ' + arg('topics') if arg('topics') else '')"/>
  <arg name="rviz" default="false" doc="true: the team view in rviz (team_view.launch)"/>
  <arg name="config" default="$(find fgddf_ros)/config/hardware_2r5t.yaml" doc="the bag's scenario (for rviz)"/>
  <arg name="rviz_config" default="$(find fgddf_ros)/config/team.rviz"/>
  <param name="/use_sim_time" value="true"/>
  <include if="$(arg rviz)" file="$(find fgddf_ros)/launch/team_view.launch">
    <arg name="config" value="$(arg config)"/> <arg name="rviz_config" value="$(arg rviz_config)"/>
  </include>
  <node pkg="rosbag" type="play" name="play" output="screen" required="true"
        args="--clock -r $(arg rate) -d $(arg delay) $(arg loop_opt) $(arg bag) $(arg topics_opt)"/>
</launch>
