"""The controller node with the real-arm parameter file (config/controller_real.yaml) over real DDS:
it starts disabled (goals rejected, the arm held), moves after ~/enable true and a goal, and a halt
for stale joint states disables it again. The test plays the robot: it publishes /joint_states (the
centre start, at rest) at 100 Hz on a private ROS_DOMAIN_ID with localhost discovery."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ros_helpers import domain_id, ros_client, spin_until, start_node, stop

from cvmpc_ros.nodes.processes import node_command
from cvmpc_ros.robot.config import load_robot_config

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.ros
def test_real_arm_parameters_start_disabled_and_halts_disable() -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from std_srvs.srv import SetBool
    from trajectory_msgs.msg import JointTrajectory

    from cvmpc_ros.nodes.conversions import diagnostic_values, to_pose_stamped

    cfg = load_robot_config()  # the file names no robot: the node's default profile
    names, q0 = list(cfg.joint_names), cfg.home_q("center")
    dom = domain_id()
    # stale_timeout 1 s instead of the file's 50 ms: this test's Python publisher on 2 shared cores
    # is no 1 kHz driver; staleness is provoked below by stopping it
    proc = start_node([*node_command("controller"), "--ros-args", "--params-file",
                       str(REPO / "config" / "controller_real.yaml"), "-p", "stale_timeout:=1.0"], dom, REPO)
    try:
        with ros_client(dom, "test_hardware_params") as (node, ex):
            diag: list[dict[str, str]] = []
            cmds: list[Any] = []
            node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diag.append(
                d) if (d := diagnostic_values(m, "controller: waiter controller")) else None, 50)
            node.create_subscription(JointTrajectory, "joint_command", cmds.append, 50)
            pub_js = node.create_publisher(JointState, "/joint_states", 10)
            pub_goal = node.create_publisher(PoseStamped, "/goal_pose", 10)
            enable = node.create_client(SetBool, "/controller/enable")
            publishing = [True]

            def publish_state() -> None:
                if not publishing[0]:
                    return
                m = JointState()
                m.header.stamp = node.get_clock().now().to_msg()
                m.name = names
                m.position = [float(x) for x in q0]
                m.velocity = [0.0] * 7
                pub_js.publish(m)

            node.create_timer(0.01, publish_state)

            def until(cond: Any, timeout: float, what: str) -> None:
                spin_until(ex, cond, timeout, what, {"controller": proc})

            def goal(p: tuple[float, float, float]) -> None:
                msg = to_pose_stamped(list(p), [1.0, 0.0, 0.0, 0.0], "world", 0.0)
                pub_goal.publish(msg)

            until(lambda: bool(diag) and len(cmds) > 3 and pub_goal.get_subscription_count() > 0, 90.0,
                  "the controller's first diagnostics and commands")
            assert diag[-1]["enabled"] == "false" and diag[-1]["status"] == "idle", diag[-1]
            assert "~/enable" in diag[-1]["reason"]
            n = len(diag)
            goal((0.5, 0.2, 0.45))
            until(lambda: any(d["status"] == "rejected-goal" and "disabled" in d["last_rejection"]
                              for d in diag[n:]), 10.0, "the goal rejected while disabled")
            k = len(cmds)
            until(lambda: len(cmds) > k + 10, 10.0, "more commands")
            for m in cmds[k:]:  # the arm is held where it is
                assert np.allclose([p.positions for p in m.points], q0[None], atol=1e-9)
                assert not np.any([p.velocities for p in m.points])
            # ~/enable true, then a goal: it moves
            until(lambda: enable.service_is_ready(), 10.0, "the ~/enable service")
            fut = enable.call_async(SetBool.Request(data=True))
            until(lambda: fut.done(), 10.0, "the ~/enable answer")
            assert fut.result().success
            n = len(diag)
            goal((0.5, 0.2, 0.45))
            until(lambda: any(d["status"] == "moving" for d in diag[n:]), 10.0, "moving")
            k = len(cmds)
            until(lambda: len(cmds) > k + 3 and np.abs([p.velocities for p in cmds[-1].points]).max() > 1e-3,
                  10.0, "a moving command")
            # the robot falls silent: halted-stale-state, and disabled (halt_disables)
            publishing[0] = False
            n = len(diag)
            until(lambda: any(d["status"] == "halted-stale-state" for d in diag[n:]), 10.0, "the stale halt")
            d = next(d for d in diag[n:] if d["status"] == "halted-stale-state")
            assert d["enabled"] == "false" and "halt_disables" in d["reason"], d
            publishing[0] = True
            n = len(diag)
            goal((0.5, 0.2, 0.45))
            until(lambda: any(d["status"] == "rejected-goal" and "disabled" in d["last_rejection"]
                              for d in diag[n:]), 10.0, "the goal rejected after the halt")
            assert proc.poll() is None
    finally:
        out = stop(proc, "controller", tail=3000)
    assert "disabled until ~/enable true" in out and "limits x0.5" in out
