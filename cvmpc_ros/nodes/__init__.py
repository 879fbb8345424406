"""Thin ROS 2 nodes of cvmpc_ros and their message conversions.

Everything that imports rclpy or ROS message packages lives here (the core below
``cvmpc_ros`` stays ROS-free). :mod:`cvmpc_ros.nodes.conversions` converts messages to and from
numpy without a running graph.
"""
