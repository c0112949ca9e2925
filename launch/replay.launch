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
  <param name="/use_sim_time" value="true"/>
  <node pkg="rosbag" type="play" name="play" output="screen" required="true"
        args="--clock -r $(arg rate) -d $(arg delay) $(arg loop_opt) $(arg bag) $(arg topics_opt)"/>
</launch>
