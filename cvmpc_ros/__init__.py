"""cvmpc_ros: Conservative Value MPC for the robot-waiter task (ROS-free core).

Nothing below this package imports rclpy except :mod:`cvmpc_ros.nodes`.
"""

__version__ = "0.1.0"
