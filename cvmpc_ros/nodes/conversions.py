"""ROS message <-> numpy conversions, in one place, usable without a running ROS graph.

Only message classes are imported (no ``rclpy.init``), so every function here is unit-testable
on plain messages. Conventions:

* joint vectors are (nq,) float64 arrays in the *configured* joint order (``joint_names``),
  whatever order a message lists its joints in;
* quaternions are w-x-y-z (the MuJoCo / core convention); ROS messages store x-y-z-w;
* stamps are float seconds; ``builtin_interfaces/Time`` is (sec, nanosec).

Invalid input raises :class:`cvmpc_ros.errors.InputError` with a message naming what was wrong.

This module converts the motion messages (joint states, trajectories, poses, twists, accelerations)
and re-exports the two other families, so that every node imports its conversions from here: the
basics (stamps, headers: :mod:`cvmpc_ros.nodes.msg_basics`) and the status messages (diagnostics,
markers: :mod:`cvmpc_ros.nodes.msg_status`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from cvmpc_ros.control import joint_trajectory as jt
from cvmpc_ros.errors import InputError
from cvmpc_ros.nodes.msg_basics import duration_to_sec, header, pose, sec_to_duration, sec_to_time, time_to_sec
from cvmpc_ros.nodes.msg_basics import finite_vector as _vec
from cvmpc_ros.nodes.msg_status import MarkerSpec, diagnostic_values, to_diagnostic_array, to_marker_array
from cvmpc_ros.rotations import rotation_to_quat_wxyz

__all__ = [
    "MarkerSpec",
    "accel_stamped_to_arrays",
    "diagnostic_values",
    "duration_to_sec",
    "joint_state_to_arrays",
    "joint_trajectory_msg_to_raw",
    "pose_stamped_to_arrays",
    "rotation_to_quat_wxyz",
    "sec_to_duration",
    "sec_to_time",
    "time_to_sec",
    "to_accel_stamped",
    "to_diagnostic_array",
    "to_joint_state",
    "to_joint_trajectory_msg",
    "to_marker_array",
    "to_pose_stamped",
    "to_twist_stamped",
    "twist_stamped_to_arrays",
]


# ---------------------------------------------------------------- helpers
def _index(msg_names: Sequence[str], joint_names: Sequence[str], what: str) -> list[int]:
    """Positions in ``msg_names`` of each of ``joint_names`` (InputError naming a missing joint)."""
    pos = {n: i for i, n in enumerate(msg_names)}
    if len(pos) != len(msg_names):
        raise InputError(f"{what}: duplicate joint names in {list(msg_names)}")
    missing = [n for n in joint_names if n not in pos]
    if missing:
        raise InputError(f"{what}: missing joint(s) {', '.join(missing)} (got {list(msg_names)})")
    return [pos[n] for n in joint_names]


def _pick(values: Sequence[float], idx: list[int], n_names: int, field: str, what: str) -> np.ndarray:
    a = np.asarray(values, dtype=np.float64)
    if a.shape != (n_names,):
        raise InputError(f"{what}: {field} has {a.size} entries for {n_names} joint names")
    out = a[idx]
    if not np.all(np.isfinite(out)):
        raise InputError(f"{what}: non-finite {field} {out.tolist()}")
    return out


# ---------------------------------------------------------------- JointState
def joint_state_to_arrays(msg: JointState, joint_names: Sequence[str]
                          ) -> tuple[np.ndarray, np.ndarray, float]:
    """``sensor_msgs/JointState`` -> (q, dq, stamp [s]) in the order of ``joint_names``.

    Extra joints in the message are ignored. An empty ``velocity`` gives dq = 0.

    Raises:
        InputError: a configured joint is missing (named), lengths disagree, or values are non-finite.
    """
    idx = _index(msg.name, joint_names, "JointState")
    n = len(msg.name)
    q = _pick(msg.position, idx, n, "position", "JointState")
    if len(msg.velocity) == 0:
        dq = np.zeros(len(joint_names))
    else:
        dq = _pick(msg.velocity, idx, n, "velocity", "JointState")
    return q, dq, time_to_sec(msg.header.stamp)


def to_joint_state(q: Sequence[float] | np.ndarray, dq: Sequence[float] | np.ndarray,
                   stamp: float | Time, joint_names: Sequence[str],
                   effort: Sequence[float] | np.ndarray | None = None) -> JointState:
    """(q, dq, stamp) -> ``sensor_msgs/JointState`` with ``joint_names`` (effort optional)."""
    n = len(joint_names)
    msg = JointState(header=header(stamp))
    msg.name = list(joint_names)
    msg.position = _vec(q, n, "q").tolist()
    msg.velocity = _vec(dq, n, "dq").tolist()
    if effort is not None:
        msg.effort = _vec(effort, n, "effort").tolist()
    return msg


# ---------------------------------------------------------------- JointTrajectory (rolling, JTC)
def joint_trajectory_msg_to_raw(msg: JointTrajectory) -> jt.RawTrajectory:
    """``trajectory_msgs/JointTrajectory`` -> :class:`~cvmpc_ros.control.joint_trajectory.RawTrajectory`,
    unchecked (the JTC rules are :func:`sim_bridge.jtc.validate`'s job): joint order, field sizes and
    values as in the message; stamp and ``time_from_start`` in float seconds."""
    points = tuple(
        jt.RawPoint(time_from_start=duration_to_sec(p.time_from_start),
                    positions=tuple(float(x) for x in p.positions),
                    velocities=tuple(float(x) for x in p.velocities),
                    accelerations=tuple(float(x) for x in p.accelerations),
                    effort=tuple(float(x) for x in p.effort))
        for p in msg.points)
    return jt.RawTrajectory(joint_names=tuple(str(n) for n in msg.joint_names),
                            stamp=time_to_sec(msg.header.stamp), points=points)


def to_joint_trajectory_msg(traj: jt.JointTrajectory, joint_names: Sequence[str]) -> JointTrajectory:
    """:class:`~cvmpc_ros.control.joint_trajectory.JointTrajectory` -> ``trajectory_msgs/JointTrajectory``
    with ``joint_names`` (the trajectory's joint order). Stamp 0.0 gives a zero header stamp (JTC:
    start on arrival); each point carries positions, and velocities / accelerations where it has them.

    Raises:
        InputError: the number of joint names differs from the trajectory's joints, or a stamp is
            negative / non-finite.
    """
    if len(joint_names) != traj.nq:
        raise InputError(f"JointTrajectory: {len(joint_names)} joint names for {traj.nq} joints")
    pos, vel, acc = traj.positions.tolist(), traj.velocities.tolist(), traj.accelerations.tolist()
    points = [
        JointTrajectoryPoint(positions=pos[i], velocities=vel[i] if traj.has_velocity[i] else [],
                             accelerations=acc[i] if traj.has_acceleration[i] else [],
                             time_from_start=sec_to_duration(float(traj.times[i])))
        for i in range(traj.times.size)]
    return JointTrajectory(header=header(float(traj.stamp)), joint_names=list(joint_names), points=points)


# ---------------------------------------------------------------- PoseStamped
def to_pose_stamped(position: Sequence[float] | np.ndarray, quat_wxyz: Sequence[float] | np.ndarray,
                    frame_id: str, stamp: float | Time) -> PoseStamped:
    """(position (3,), quaternion w-x-y-z, frame, stamp) -> ``geometry_msgs/PoseStamped``."""
    return PoseStamped(header=header(stamp, frame_id), pose=pose(position, quat_wxyz))


def pose_stamped_to_arrays(msg: PoseStamped) -> tuple[np.ndarray, np.ndarray, str, float]:
    """``geometry_msgs/PoseStamped`` -> (position (3,), unit quaternion w-x-y-z, frame_id, stamp [s]).

    Raises:
        InputError: non-finite values or a (near-)zero quaternion; others are normalised.
    """
    pp, o = msg.pose.position, msg.pose.orientation
    p = _vec([pp.x, pp.y, pp.z], 3, "PoseStamped position")
    qv = _vec([o.w, o.x, o.y, o.z], 4, "PoseStamped orientation")
    norm = float(np.linalg.norm(qv))
    if norm < 1e-9:
        raise InputError("PoseStamped orientation: zero quaternion")
    return p, qv / norm, msg.header.frame_id, time_to_sec(msg.header.stamp)


# ---------------------------------------------------------------- TwistStamped / AccelStamped
def to_twist_stamped(linear: Sequence[float] | np.ndarray, angular: Sequence[float] | np.ndarray,
                     frame_id: str, stamp: float | Time) -> TwistStamped:
    """(v (3,) [m/s], w (3,) [rad/s], frame, stamp) -> ``geometry_msgs/TwistStamped``."""
    v = _vec(linear, 3, "twist linear")
    w = _vec(angular, 3, "twist angular")
    msg = TwistStamped(header=header(stamp, frame_id))
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = v.tolist()
    msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z = w.tolist()
    return msg


def twist_stamped_to_arrays(msg: TwistStamped) -> tuple[np.ndarray, np.ndarray, str, float]:
    """``geometry_msgs/TwistStamped`` -> (v (3,), w (3,), frame_id, stamp [s])."""
    lin, ang = msg.twist.linear, msg.twist.angular
    return (_vec([lin.x, lin.y, lin.z], 3, "TwistStamped linear"),
            _vec([ang.x, ang.y, ang.z], 3, "TwistStamped angular"),
            msg.header.frame_id, time_to_sec(msg.header.stamp))


def to_accel_stamped(linear: Sequence[float] | np.ndarray, angular: Sequence[float] | np.ndarray,
                     frame_id: str, stamp: float | Time) -> AccelStamped:
    """(a (3,) [m/s^2], alpha (3,) [rad/s^2], frame, stamp) -> ``geometry_msgs/AccelStamped``."""
    a = _vec(linear, 3, "accel linear")
    al = _vec(angular, 3, "accel angular")
    msg = AccelStamped(header=header(stamp, frame_id))
    msg.accel.linear.x, msg.accel.linear.y, msg.accel.linear.z = a.tolist()
    msg.accel.angular.x, msg.accel.angular.y, msg.accel.angular.z = al.tolist()
    return msg


def accel_stamped_to_arrays(msg: AccelStamped) -> tuple[np.ndarray, np.ndarray, str, float]:
    """``geometry_msgs/AccelStamped`` -> (a (3,), alpha (3,), frame_id, stamp [s])."""
    lin, ang = msg.accel.linear, msg.accel.angular
    return (_vec([lin.x, lin.y, lin.z], 3, "AccelStamped linear"),
            _vec([ang.x, ang.y, ang.z], 3, "AccelStamped angular"),
            msg.header.frame_id, time_to_sec(msg.header.stamp))
