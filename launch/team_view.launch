<launch>
  <!-- The operator's live view: the team-view node (markers of the motion capture, the robots, each
       link's last fusion outcome and every robot's 2-sigma estimates) and rviz with its configuration.
       Included by experiment.launch and replay.launch with rviz:=true; on its own:
       roslaunch fgddf_ros team_view.launch config:=SCENARIO rviz_config:=$(find fgddf_ros)/config/team.rviz -->
  <arg name="config" default="$(find fgddf_ros)/config/hardware_2r5t.yaml" doc="scenario YAML"/>
  <arg name="rviz_config" default="$(find fgddf_ros)/config/team.rviz"
       doc="rviz configuration (fgddf experiment writes one per scenario: OUT/team_SCENARIO.rviz)"/>
  <arg name="output" default="log"/>
  <node pkg="fgddf_ros" type="team_view_node" name="team_view" output="$(arg output)">
    <param name="scenario" value="$(arg config)"/>
  </node>
  <node pkg="rviz" type="rviz" name="rviz" args="-d $(arg rviz_config)" output="$(arg output)"/>
</launch>
