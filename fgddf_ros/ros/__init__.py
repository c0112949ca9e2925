"""ROS 1 adapters of fgddf_ros: the only part of the package that imports rospy.

Nodes in ``nodes/`` are thin executables that call :func:`fusion_node.main`,
:func:`vicon_node.main` and :func:`mocap_sim.main`.
"""
