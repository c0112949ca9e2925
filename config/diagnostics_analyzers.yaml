# diagnostic_aggregator analyzers for a team of fgddf_ros robots (robot1 ... robot10): the status
# reads per robot and per link in rqt_robot_monitor. On a Jackal (ROS Noetic):
#   rosparam load config/diagnostics_analyzers.yaml /diagnostic_aggregator
#   rosrun diagnostic_aggregator aggregator_node
# Written by fgddf_ros.runtime.health.aggregator_config (tests/runtime/test_health.py checks that
# this file is its output and that it routes every status a team publishes); docs/ros.md, "Diagnostics".
analyzers:
  fgddf_ros:
    type: diagnostic_aggregator/AnalyzerGroup
    path: fgddf_ros
    analyzers:
      robot1:
        type: diagnostic_aggregator/AnalyzerGroup
        path: robot1
        analyzers:
          fusion:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Fusion
            startswith:
            - 'robot1/fusion: status'
            - 'robot1/fusion: step rate'
          links:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Links
            startswith:
            - 'robot1/fusion: link '
          vicon:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Vicon
            startswith:
            - 'robot1/vicon: '
      robot2:
        type: diagnostic_aggregator/AnalyzerGroup
        path: robot2
        analyzers:
          fusion:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Fusion
            startswith:
            - 'robot2/fusion: status'
            - 'robot2/fusion: step rate'
          links:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Links
            startswith:
            - 'robot2/fusion: link '
          vicon:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Vicon
            startswith:
            - 'robot2/vicon: '
      robot3:
        type: diagnostic_aggregator/AnalyzerGroup
        path: robot3
        analyzers:
          fusion:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Fusion
            startswith:
            - 'robot3/fusion: status'
            - 'robot3/fusion: step rate'
          links:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Links
            startswith:
            - 'robot3/fusion: link '
          vicon:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Vicon
            startswith:
            - 'robot3/vicon: '
      robot4:
        type: diagnostic_aggregator/AnalyzerGroup
        path: robot4
        analyzers:
          fusion:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Fusion
            startswith:
            - 'robot4/fusion: status'
            - 'robot4/fusion: step rate'
          links:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Links
            startswith:
            - 'robot4/fusion: link '
          vicon:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Vicon
            startswith:
            - 'robot4/vicon: '
      robot5:
        type: diagnostic_aggregator/AnalyzerGroup
        path: robot5
        analyzers:
          fusion:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Fusion
            startswith:
            - 'robot5/fusion: status'
            - 'robot5/fusion: step rate'
          links:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Links
            startswith:
            - 'robot5/fusion: link '
          vicon:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Vicon
            startswith:
            - 'robot5/vicon: '
      robot6:
        type: diagnostic_aggregator/AnalyzerGroup
        path: robot6
        analyzers:
          fusion:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Fusion
            startswith:
            - 'robot6/fusion: status'
            - 'robot6/fusion: step rate'
          links:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Links
            startswith:
            - 'robot6/fusion: link '
          vicon:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Vicon
            startswith:
            - 'robot6/vicon: '
      robot7:
        type: diagnostic_aggregator/AnalyzerGroup
        path: robot7
        analyzers:
          fusion:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Fusion
            startswith:
            - 'robot7/fusion: status'
            - 'robot7/fusion: step rate'
          links:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Links
            startswith:
            - 'robot7/fusion: link '
          vicon:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Vicon
            startswith:
            - 'robot7/vicon: '
      robot8:
        type: diagnostic_aggregator/AnalyzerGroup
        path: robot8
        analyzers:
          fusion:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Fusion
            startswith:
            - 'robot8/fusion: status'
            - 'robot8/fusion: step rate'
          links:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Links
            startswith:
            - 'robot8/fusion: link '
          vicon:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Vicon
            startswith:
            - 'robot8/vicon: '
      robot9:
        type: diagnostic_aggregator/AnalyzerGroup
        path: robot9
        analyzers:
          fusion:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Fusion
            startswith:
            - 'robot9/fusion: status'
            - 'robot9/fusion: step rate'
          links:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Links
            startswith:
            - 'robot9/fusion: link '
          vicon:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Vicon
            startswith:
            - 'robot9/vicon: '
      robot10:
        type: diagnostic_aggregator/AnalyzerGroup
        path: robot10
        analyzers:
          fusion:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Fusion
            startswith:
            - 'robot10/fusion: status'
            - 'robot10/fusion: step rate'
          links:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Links
            startswith:
            - 'robot10/fusion: link '
          vicon:
            type: diagnostic_aggregator/GenericAnalyzer
            path: Vicon
            startswith:
            - 'robot10/vicon: '
