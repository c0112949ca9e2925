"""Layer 3, analysis: metrics (NEES, consistency), bags read without ROS (rosbags),
ground truth, evaluation, replay, tables and plots. Imports the engine, the scenario and
the runtime (replay drives the runtime offline); never rospy.
"""
