"""ROS message <-> numpy conversions: round trips and the error cases (message classes only, no graph)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from cvmpc_ros.errors import CvmpcError, InputError
from cvmpc_ros.nodes.conversions import (
    duration_to_sec,
    joint_state_to_arrays,
    pose_stamped_to_arrays,
    sec_to_duration,
    sec_to_time,
    time_to_sec,
    to_joint_state,
    to_pose_stamped,
)

NAMES = [f"panda_joint{i}" for i in range(1, 8)]


def test_input_error_is_a_cvmpc_error() -> None:
    assert issubclass(InputError, CvmpcError)


@pytest.mark.parametrize("t", [0.0, 1e-9, 0.02, 1.5, 12345.999999999])
def test_time_round_trip(t: float) -> None:
    st = sec_to_time(t)
    assert 0 <= st.nanosec < 1_000_000_000
    assert time_to_sec(st) == pytest.approx(t, abs=1e-9)


def test_time_rounds_carry_into_seconds() -> None:
    st = sec_to_time(2.9999999999)
    assert (st.sec, st.nanosec) == (3, 0)


@pytest.mark.parametrize("t", [-0.1, math.nan, math.inf])
def test_time_rejects_bad(t: float) -> None:
    with pytest.raises(InputError):
        sec_to_time(t)


@pytest.mark.parametrize("t", [0.0, 0.25, -0.25, -1.5])
def test_duration_round_trip(t: float) -> None:
    assert duration_to_sec(sec_to_duration(t)) == pytest.approx(t, abs=1e-9)


def test_joint_state_round_trip(rng: np.random.Generator) -> None:
    q, dq = rng.normal(size=7), rng.normal(size=7)
    msg = to_joint_state(q, dq, 3.25, NAMES, effort=np.ones(7))
    assert list(msg.name) == NAMES and list(msg.effort) == [1.0] * 7
    q2, dq2, t = joint_state_to_arrays(msg, NAMES)
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(dq2, dq)
    assert t == pytest.approx(3.25)


def test_joint_state_reorders_by_name_and_ignores_extras(rng: np.random.Generator) -> None:
    q, dq = rng.normal(size=7), rng.normal(size=7)
    perm = rng.permutation(7)
    msg = JointState()
    msg.name = [NAMES[i] for i in perm] + ["panda_finger_joint1"]
    msg.position = [*q[perm].tolist(), 0.04]
    msg.velocity = [*dq[perm].tolist(), 0.0]
    q2, dq2, _ = joint_state_to_arrays(msg, NAMES)
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(dq2, dq)


def test_joint_state_empty_velocity_is_zero() -> None:
    msg = JointState(name=NAMES, position=[0.1] * 7)
    _, dq, _ = joint_state_to_arrays(msg, NAMES)
    np.testing.assert_array_equal(dq, np.zeros(7))


def test_joint_state_missing_joint_is_named() -> None:
    msg = JointState(name=NAMES[:6], position=[0.0] * 6, velocity=[0.0] * 6)
    with pytest.raises(InputError, match="panda_joint7"):
        joint_state_to_arrays(msg, NAMES)


def test_joint_state_bad_length_and_nan() -> None:
    with pytest.raises(InputError, match="position"):
        joint_state_to_arrays(JointState(name=NAMES, position=[0.0] * 6), NAMES)
    with pytest.raises(InputError, match="non-finite"):
        joint_state_to_arrays(JointState(name=NAMES, position=[0.0] * 6 + [math.nan]), NAMES)


def test_pose_round_trip() -> None:
    p = np.array([0.4, -0.1, 0.6])
    quat = np.array([0.5, 0.5, -0.5, 0.5])  # w-x-y-z
    msg = to_pose_stamped(p, quat, "world", 1.0)
    assert msg.header.frame_id == "world"
    assert (msg.pose.orientation.w, msg.pose.orientation.x) == (0.5, 0.5)
    p2, q2, frame, t = pose_stamped_to_arrays(msg)
    np.testing.assert_array_equal(p2, p)
    np.testing.assert_allclose(q2, quat)
    assert frame == "world" and t == pytest.approx(1.0)


def test_pose_normalises_and_rejects_zero() -> None:
    msg = to_pose_stamped([0, 0, 0], [2.0, 0, 0, 0], "tray", Time(sec=1))
    _, q, _, _ = pose_stamped_to_arrays(msg)
    np.testing.assert_allclose(q, [1.0, 0, 0, 0])
    msg.pose.orientation.w = 0.0
    with pytest.raises(InputError, match="zero quaternion"):
        pose_stamped_to_arrays(msg)
    msg.pose.position.x = math.nan
    with pytest.raises(InputError):
        pose_stamped_to_arrays(msg)


# ---------------------------------------------------------------- rolling JTC trajectories
def test_joint_trajectory_msg_round_trip() -> None:
    from cvmpc_ros.control.joint_trajectory import rolling
    from cvmpc_ros.nodes.conversions import joint_trajectory_msg_to_raw, to_joint_trajectory_msg

    rng = np.random.default_rng(0)
    q, dq, ddq = (rng.normal(0.0, 1.0, (5, 7)) for _ in range(3))
    traj = rolling(12.345678901, 0.02, q, dq, ddq)
    msg = to_joint_trajectory_msg(traj, NAMES)
    assert isinstance(msg, JointTrajectory) and list(msg.joint_names) == NAMES
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345678901)
    assert (msg.points[2].time_from_start.sec, msg.points[2].time_from_start.nanosec) == (0, 60_000_000)
    raw = joint_trajectory_msg_to_raw(msg)
    assert raw.joint_names == tuple(NAMES) and raw.stamp == pytest.approx(12.345678901, abs=1e-9)
    assert [p.time_from_start for p in raw.points] == pytest.approx(list(traj.times), abs=1e-12)
    for i, p in enumerate(raw.points):
        assert p.positions == tuple(q[i]) and p.velocities == tuple(dq[i]) and p.accelerations == tuple(ddq[i])
        assert p.effort == ()
    # a real message goes through the independent JTC-rules checker (last point at rest)
    from jtc_rules import violations

    assert violations(msg, NAMES, 12.4) == ["last point not at rest"]
    dq[-1] = 0.0
    assert violations(to_joint_trajectory_msg(rolling(12.3, 0.02, q, dq, ddq), NAMES), NAMES, 12.4) == []


def test_joint_trajectory_msg_zero_stamp_and_missing_fields() -> None:
    from cvmpc_ros.control.joint_trajectory import JointTrajectory as Traj
    from cvmpc_ros.nodes.conversions import joint_trajectory_msg_to_raw, to_joint_trajectory_msg

    traj = Traj(stamp=0.0, times=np.array([0.1, 0.2]), positions=np.ones((2, 7)), velocities=np.zeros((2, 7)),
                accelerations=np.zeros((2, 7)), has_velocity=np.array([False, True]),
                has_acceleration=np.array([False, False]))
    msg = to_joint_trajectory_msg(traj, NAMES)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 0)
    assert len(msg.points[0].velocities) == 0 and len(msg.points[1].velocities) == 7
    assert all(len(p.accelerations) == 0 for p in msg.points)
    raw = joint_trajectory_msg_to_raw(msg)
    assert raw.stamp == 0.0 and raw == traj.to_raw(NAMES)
    with pytest.raises(InputError):
        to_joint_trajectory_msg(traj, NAMES[:6])


# ---------------------------------------------------------------- diagnostics and markers (msg_status)
def test_diagnostic_array_formats_values_and_reads_back() -> None:
    from diagnostic_msgs.msg import DiagnosticStatus

    from cvmpc_ros.nodes.conversions import diagnostic_values, to_diagnostic_array

    values = {"holding": True, "lag_ms": 1.0 / 3.0, "received": 12, "goal": np.array([0.5, -0.25, 0.4]),
              "limits": (1, 2.5), "mode": "sync"}
    m = to_diagnostic_array("sim_bridge: simulated robot", "warn", "running", values, stamp=2.5, hardware_id="hw")
    (st,) = m.status
    assert (st.name, st.message, st.hardware_id, st.level) == ("sim_bridge: simulated robot", "running", "hw",
                                                               DiagnosticStatus.WARN)
    assert time_to_sec(m.header.stamp) == 2.5
    d = diagnostic_values(m, "sim_bridge: simulated robot")
    assert d == {"holding": "true", "lag_ms": "0.333333", "received": "12", "goal": "0.5, -0.25, 0.4",
                 "limits": "1, 2.5", "mode": "sync", "message": "running", "level": "1"}
    assert diagnostic_values(m, "controller: waiter controller") == {}, "another node's status"
    assert diagnostic_values(st)["received"] == "12" and diagnostic_values(m)["mode"] == "sync"
    with pytest.raises(InputError, match="level"):
        to_diagnostic_array("x", "fatal", "", {}, stamp=0.0)


def test_marker_array_poses_sizes_colours_and_deletes() -> None:
    from visualization_msgs.msg import Marker

    from cvmpc_ros.nodes.conversions import MarkerSpec, to_marker_array

    s = math.sqrt(0.5)
    specs = [MarkerSpec(1, "box", [0.1, 0.2, 0.3], [s, 0.0, 0.0, s], [0.3, 0.2, 0.01], (0.5, 0.5, 0.5, 1.0)),
             MarkerSpec(2, "cylinder", np.zeros(3), [1.0, 0.0, 0.0, 0.0], [0.1, 0.1, 0.2], (1.0, 0.0, 0.0, 0.5))]
    m = to_marker_array(specs, "world", 3.0, "sim_bridge", delete_ids=(3,))
    box, cyl, gone = m.markers
    assert (box.type, cyl.type, gone.action) == (Marker.CUBE, Marker.CYLINDER, Marker.DELETE)
    assert (box.ns, box.id, gone.id, box.header.frame_id) == ("sim_bridge", 1, 3, "world")
    assert time_to_sec(box.header.stamp) == 3.0
    o = box.pose.orientation
    assert (o.x, o.y, o.z, o.w) == pytest.approx((0.0, 0.0, s, s)), "w-x-y-z in, x-y-z-w in the message"
    assert (box.pose.position.x, box.pose.position.y, box.pose.position.z) == pytest.approx((0.1, 0.2, 0.3))
    assert (cyl.scale.z, cyl.color.r, cyl.color.a) == pytest.approx((0.2, 1.0, 0.5))
    bad = [(MarkerSpec(4, "cone", np.zeros(3), [1, 0, 0, 0], [1, 1, 1], (1, 1, 1, 1)), "shape 'cone'"),
           (MarkerSpec(4, "box", np.zeros(3), [1, 0, 0, 0], [1, 0, 1], (1, 1, 1, 1)), "sizes must be > 0"),
           (MarkerSpec(4, "box", np.zeros(3), [1, 0, 0, 0], [1, 1, 1], (1, 1, 2, 1)), "colour components"),
           (MarkerSpec(4, "box", [0, math.nan, 0], [1, 0, 0, 0], [1, 1, 1], (1, 1, 1, 1)), "non-finite")]
    for spec, what in bad:
        with pytest.raises(InputError, match=what):
            to_marker_array([spec], "world", 0.0, "ns")
