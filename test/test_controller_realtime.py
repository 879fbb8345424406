"""The controller's real-time path over real DDS: sim_bridge and controller both in real time.

The lockstep tests (test_controller_node.py) exercise the loop's logic; this one exercises what
only real time has: the planner and output threads, the plans that cover an overrunning step and
the output thread's check that states still arrive. Nothing here is timed against a target (the
50 Hz criterion is ``cvmpc bench-realtime``'s); it checks outcomes: the goal is reached with the
cube on the tray, no command was dropped and the stream did not stop for the bridge's watchdog
(but for one machine stall); disabled mid-motion, the commands come to rest; a killed bridge halts
the controller.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import domain_id, ros_client, spin_until, start_node, stop

from cvmpc_ros.nodes.processes import node_command

REPO = Path(__file__).resolve().parents[1]
GOAL = (0.45, 0.25, 0.50)  # [m] world, as in the lockstep test
GOAL_2 = (0.55, -0.25, 0.40)  # [m] a longer move, disabled on the way
TOL = 0.02  # [m] reached / slip limit


@pytest.mark.ros
def test_realtime_goal_reached_and_killed_bridge_halts() -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import Float64
    from std_srvs.srv import SetBool
    from trajectory_msgs.msg import JointTrajectory

    from cvmpc_ros.nodes.conversions import diagnostic_values, pose_stamped_to_arrays, to_pose_stamped

    dom = domain_id()
    bridge = start_node([*node_command("sim_bridge"), "--ros-args", "--params-file",
                         str(REPO / "config" / "sim_bridge.yaml"), "-p", "sync:=false"], dom, REPO)
    controller = start_node([*node_command("controller"), "--ros-args",
                             "--params-file", str(REPO / "config" / "controller.yaml"), "-p", "sync:=false",
                             "-p", "use_sim_time:=true"], dom, REPO)
    procs = {"controller": controller, "sim_bridge": bridge}
    ctl_diag: list[dict[str, str]] = []
    bridge_diag: list[dict[str, str]] = []
    tray: list[np.ndarray] = []
    slip: list[float] = []
    arrivals: list[float] = []
    speeds: list[float] = []  #: max |dq| of each command [rad/s]
    try:
        with ros_client(dom, "test_controller_realtime") as (node, ex):
            def on_diag(m: DiagnosticArray) -> None:
                for key, out in (("controller: waiter controller", ctl_diag),
                                 ("sim_bridge: simulated robot", bridge_diag)):
                    d = diagnostic_values(m, key)
                    if d:
                        out.append(d)

            node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
            node.create_subscription(PoseStamped, "/sim/tray_pose",
                                     lambda m: tray.append(pose_stamped_to_arrays(m)[0]), 10)
            node.create_subscription(Float64, "/sim/slip", lambda m: slip.append(m.data), 10)
            def on_command(m: JointTrajectory) -> None:
                arrivals.append(time.monotonic())
                speeds.append(float(np.max(np.abs(m.points[0].velocities))))

            node.create_subscription(JointTrajectory, "joint_command", on_command, 50)
            pub = node.create_publisher(PoseStamped, "/goal_pose", 10)
            spin_until(ex, lambda: len(ctl_diag) > 0 and len(tray) > 0 and pub.get_subscription_count() > 0,
                       90.0, "the controller's first diagnostics and goal subscription", procs)
            spin_until(ex, lambda: len(bridge_diag) > 0, 10.0, "the bridge's diagnostics", procs)
            b0 = bridge_diag[-1]
            msg = to_pose_stamped(list(GOAL), [1.0, 0.0, 0.0, 0.0], "world", 0.0)
            n_slip = len(slip)
            pub.publish(msg)
            spin_until(ex, lambda: any(d["status"] == "reached" for d in ctl_diag), 60.0,
                       f"status reached (last: {ctl_diag[-1]})", procs)
            spin_until(ex, lambda: float(np.linalg.norm(tray[-1] - np.array(GOAL))) < TOL, 10.0,
                       "the simulated tray at the goal", procs)
            n = len(bridge_diag)
            spin_until(ex, lambda: len(bridge_diag) > n, 5.0, "the bridge's next diagnostics", procs)
            b1, d = bridge_diag[-1], ctl_diag[-1]
            per = np.diff(arrivals) * 1e3
            print(f"real time: reached, max slip {max(slip[n_slip:]) * 1e3:.1f} mm; command period "
                  f"median {np.median(per):.1f} ms, p95 {np.percentile(per, 95):.1f} ms; step median "
                  f"{d['step_ms_median']} ms; fallbacks {d['fallbacks']}; bridge {b1}")
            assert max(slip[n_slip:]) < TOL
            # no command was dropped, and the stream did not stop for the bridge's command_timeout
            # (0.1 s) — at most once: a stall of the whole machine does that too (one of 12 bench
            # minutes had one), which is not what this checks
            assert int(b1["dropped_full_queue"]) == int(b0["dropped_full_queue"]), (b0, b1)
            assert int(b1["brakes"]) - int(b0["brakes"]) <= 1, (b0, b1)

            # disabled mid-motion: the commands come to rest, the status says why
            pub.publish(to_pose_stamped(list(GOAL_2), [1.0, 0.0, 0.0, 0.0], "world", 0.0))
            spin_until(ex, lambda: bool(speeds) and speeds[-1] > 0.2, 20.0, "the arm moving to the second goal",
                       procs)
            cli = node.create_client(SetBool, "/controller/enable")
            assert cli.wait_for_service(timeout_sec=10.0)
            fut = cli.call_async(SetBool.Request(data=False))
            spin_until(ex, fut.done, 10.0, "the ~/enable answer", procs)
            n_cmd = len(speeds)
            spin_until(ex, lambda: len(speeds) > n_cmd + 5 and speeds[-1] == 0.0, 5.0,
                       f"commands at rest after disabling (last |dq| {speeds[-1]:.3f} rad/s)", procs)
            assert any(x["status"] == "idle" for x in ctl_diag[-3:]), ctl_diag[-1]

            # the bridge dies: no state arrives, the controller halts and says why
            bridge.send_signal(signal.SIGKILL)
            bridge.wait(timeout=5)
            del procs["sim_bridge"]
            n = len(ctl_diag)
            spin_until(ex, lambda: any(x["status"] == "halted-stale-state" for x in ctl_diag[n:]), 10.0,
                       "status halted-stale-state", procs)
            assert controller.poll() is None
    finally:
        stop(controller, "controller", tail=3000)
        stop(bridge, "sim_bridge", tail=3000)
