"""What an episode bag holds: the topics, their types and the recorder's events.

One bag per episode, a single ``.mcap`` file (``ros2 bag info FILE.mcap`` and Foxglove open it).
File names: ``<output_dir>/<prefix>_<YYYYmmdd-HHMMSS>_<NNNN>.mcap`` with NNNN the episode counter
of that recorder run. The file's MCAP metadata record ``cvmpc_episode`` carries JSON-free string
fields: object, seed, start, goal, source.

The tray state (``/tray/pose``, ``/tray/twist``, ``/tray/accel``: world frame, computed exactly
from the commanded (q, dq, ddq)) is what the offline learner reads; joint states and commands
are stored for replay and debugging, never learned from. ``/sim/*`` exist only in simulation.
"""

from __future__ import annotations

#: topic -> ROS 2 message type of everything an episode bag may contain.
TOPICS: dict[str, str] = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/joint_command": "trajectory_msgs/msg/JointTrajectory",
    "/goal_pose": "geometry_msgs/msg/PoseStamped",
    "/tray/pose": "geometry_msgs/msg/PoseStamped",
    "/tray/twist": "geometry_msgs/msg/TwistStamped",
    "/tray/accel": "geometry_msgs/msg/AccelStamped",
    "/sim/tray_pose": "geometry_msgs/msg/PoseStamped",
    "/sim/object_pose": "geometry_msgs/msg/PoseStamped",
    "/sim/slip": "std_msgs/msg/Float64",
    "/recorder/events": "std_msgs/msg/Header",
}

#: The tray-state topics labeling needs.
TRAY_TOPICS = ("/tray/pose", "/tray/twist", "/tray/accel")

#: ``/recorder/events`` is a std_msgs/Header: ``stamp`` is the event time, ``frame_id`` its kind.
EVENT_TOPIC = "/recorder/events"
EVENT_SLIP = "slip"  #: the operator saw the object slip (``~/mark_slip``)
EVENT_START = "episode_start"
EVENT_STOP = "episode_stop"

EPISODE_METADATA = "cvmpc_episode"
