"""Build the episode-bag messages as rosbags objects (no rclpy), from numpy values."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from cvmpc_ros.bags.typestore import msg_class


def _time(t_ns: int) -> Any:
    return msg_class("builtin_interfaces/msg/Time")(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def header(t_ns: int, frame_id: str = "") -> Any:
    return msg_class("std_msgs/msg/Header")(stamp=_time(t_ns), frame_id=frame_id)


def _vec3(v: Sequence[float] | np.ndarray) -> Any:
    return msg_class("geometry_msgs/msg/Vector3")(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def joint_state(t_ns: int, names: Sequence[str], q: np.ndarray, dq: np.ndarray,
                effort: np.ndarray | None = None) -> Any:
    return msg_class("sensor_msgs/msg/JointState")(
        header=header(t_ns), name=list(names), position=np.asarray(q, dtype=np.float64),
        velocity=np.asarray(dq, dtype=np.float64),
        effort=np.asarray(effort if effort is not None else [], dtype=np.float64))


def joint_command(stamp_ns: int, names: Sequence[str], times: np.ndarray, q: np.ndarray, dq: np.ndarray,
                  ddq: np.ndarray) -> Any:
    """A rolling trajectory: header stamp ``stamp_ns``, points at ``times`` (M,) [s] after it with
    (M, nq) positions, velocities and accelerations."""
    dur = msg_class("builtin_interfaces/msg/Duration")
    pt = msg_class("trajectory_msgs/msg/JointTrajectoryPoint")
    points = [pt(positions=np.asarray(q[i], dtype=np.float64), velocities=np.asarray(dq[i], dtype=np.float64),
                 accelerations=np.asarray(ddq[i], dtype=np.float64), effort=np.zeros(0, dtype=np.float64),
                 time_from_start=dur(sec=round(times[i] * 1e9) // 1_000_000_000,
                                     nanosec=round(times[i] * 1e9) % 1_000_000_000))
              for i in range(len(times))]
    return msg_class("trajectory_msgs/msg/JointTrajectory")(header=header(stamp_ns), joint_names=list(names),
                                                            points=points)


def pose_stamped(t_ns: int, frame: str, p: np.ndarray, quat_wxyz: np.ndarray) -> Any:
    pt = msg_class("geometry_msgs/msg/Point")(x=float(p[0]), y=float(p[1]), z=float(p[2]))
    q = msg_class("geometry_msgs/msg/Quaternion")(w=float(quat_wxyz[0]), x=float(quat_wxyz[1]),
                                                  y=float(quat_wxyz[2]), z=float(quat_wxyz[3]))
    pose = msg_class("geometry_msgs/msg/Pose")(position=pt, orientation=q)
    return msg_class("geometry_msgs/msg/PoseStamped")(header=header(t_ns, frame), pose=pose)


def twist_stamped(t_ns: int, frame: str, v: np.ndarray, w: np.ndarray) -> Any:
    tw = msg_class("geometry_msgs/msg/Twist")(linear=_vec3(v), angular=_vec3(w))
    return msg_class("geometry_msgs/msg/TwistStamped")(header=header(t_ns, frame), twist=tw)


def accel_stamped(t_ns: int, frame: str, a: np.ndarray, alpha: np.ndarray) -> Any:
    ac = msg_class("geometry_msgs/msg/Accel")(linear=_vec3(a), angular=_vec3(alpha))
    return msg_class("geometry_msgs/msg/AccelStamped")(header=header(t_ns, frame), accel=ac)


def float64(x: float) -> Any:
    return msg_class("std_msgs/msg/Float64")(data=float(x))
