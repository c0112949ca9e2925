"""fgddf_ros: heterogeneous factor-graph decentralized data fusion for ROS 1 robot teams."""
__version__ = "0.1.0"
