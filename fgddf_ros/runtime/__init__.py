"""Layer 2, the node runtime: what a robot's fusion node does on each tick and each message,
without ROS (step clock, measurement intake, message protocol with acks, counters).
The ROS node, replay and the protocol tests drive it with explicit times.
Imports only :mod:`fgddf_ros.engine` and :mod:`fgddf_ros.scenario`.
"""
