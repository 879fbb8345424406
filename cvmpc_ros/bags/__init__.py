"""ROS 2 MCAP episode bags (profile ros2, CDR messages, ros2msg schemas), written and read
without rclpy (CDR and message definitions from ``rosbags``' Jazzy type store)."""
