<launch>
  <!-- Replay a recorded bag on simulated time (rosbag play clock) for inspection in rviz or
       for offline nodes: roslaunch fgddf_ros replay.launch bag:=/path/run.bag rate:=1.0 -->
  <arg name="bag" doc="bag to play"/>
  <arg name="rate" default="1.0"/>
  <arg name="loop" default="false"/>
  <param name="/use_sim_time" value="true"/>
  <node pkg="rosbag" type="play" name="play" output="screen" required="true"
        args="--clock -r $(arg rate) $(eval '--loop' if arg('loop') else '') $(arg bag)"/>
</launch>
