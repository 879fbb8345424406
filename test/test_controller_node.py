"""The controller node: its ROS-free loop, and over real DDS with sim_bridge in lockstep.

The DDS tests share one module-scoped pair of subprocesses (sim_bridge sync:=true and controller
sync:=true, mpc-friction, use_sim_time) on a private ROS_DOMAIN_ID with localhost discovery, and
run in file order: bad goals are rejected, a goal is reached without slip, killing the bridge
halts the controller with a stale-state status and a restarted bridge plus a new goal resumes.
"""

from __future__ import annotations

import math
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ros_helpers import domain_id, ros_client, spin_until, start_node, stop

from cvmpc_ros.nodes.processes import node_command

REPO = Path(__file__).resolve().parents[1]
GOAL = (0.45, 0.25, 0.50)  # [m] world
GOAL_2 = (0.45, -0.15, 0.45)  # [m] driving to it when the bridge is killed
TOL = 0.02  # [m] reached / slip limit


# ---------------------------------------------------------------- without ROS running
def test_help_exits_zero_and_lists_interfaces() -> None:
    r = subprocess.run([*node_command("controller"), "--help"], capture_output=True,
                       text=True, timeout=60, cwd=REPO)
    assert r.returncode == 0, r.stderr
    for word in ("/joint_states", "/goal_pose", "joint_command", "/tray/twist", "/diagnostics", "~/enable",
                 "stale_timeout", "sync", "controller", "model", "halted-stale-state"):
        assert word in r.stdout, word


@pytest.fixture(scope="module")
def loop() -> Any:
    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.control.loop import ControlLoop, LoopConfig

    ctl = make_controller("mpc-goal", "cube")
    return ControlLoop(ctl, ctl.planner(), LoopConfig())


def test_loop_rejects_goals_brakes_on_stale_states_and_resumes(loop: Any) -> None:
    """The ROS-free state machine on a fake clock: rejection, moving, stale halt with the planned
    stop, resume on a new goal only, re-anchoring, disable, a restarted robot clock."""
    from jtc_rules import violations

    from cvmpc_ros.control import loop as lp
    from cvmpc_ros.nodes.conversions import to_joint_trajectory_msg

    names = list(loop.ctl.panda.config.joint_names)
    D = loop.planner.cfg.commit_periods
    q0 = loop.ctl.panda.config.home_q("center")

    def ok(tk: Any, t: float) -> Any:
        assert tk is not None and violations(to_joint_trajectory_msg(tk.trajectory, names), names, t) == []
        return tk

    t0 = 1.0
    assert loop.tick(t0, t0) is None and loop.status == lp.IDLE  # no state yet
    loop.on_joint_state(q0, np.zeros(7), t0, t0)
    tk = ok(loop.tick(t0, t0), t0)
    assert loop.status == lp.IDLE and not tk.stepped
    np.testing.assert_allclose(tk.trajectory.positions, q0[None].repeat(len(tk.trajectory.times), 0))
    assert loop.tick(t0 + 0.005, t0 + 0.005) is None  # the same period: sent already
    assert loop.on_goal(np.array([0.5, 0.0, 0.45]), "tray") and loop.status == lp.REJECTED_GOAL
    assert "frame" in loop.last_rejection
    assert "outside the workspace" in loop.on_goal(np.array([2.0, 0.0, 0.45]), "world")
    assert loop.on_goal(np.array([0.5, 0.2, 0.45]), "world") == ""
    t = t0
    for _ in range(15):  # the robot tracks perfectly: the measured state is the desired one
        t += 0.02
        q, dq, _ = loop.planner.desired(t)
        loop.on_joint_state(q, dq, t, t)
        tk = ok(loop.tick(t, t), t)
    assert loop.status == lp.MOVING and tk.stepped and np.abs(tk.dq).max() > 0.05
    # the states stop: after stale_timeout the loop halts and sends its knots with a stop right after
    # the committed ones (not the plan), then the same stop again; at rest at its end. A goal accepted
    # just before (never active) is dropped with the halt: it must not resume motion later
    assert loop.on_goal(np.array([0.45, -0.1, 0.5]), "world") == ""
    t += 0.08
    tk = ok(loop.tick(t, t), t)
    assert loop.status == lp.HALTED_STALE and "no new joint state" in loop.reason and not tk.stepped
    stop = tk.trajectory
    assert not np.any(stop.velocities[-1]) and np.abs(stop.velocities[D - 1]).max() > 0.0
    a_lim = loop.planner.tail.a_lim
    assert np.all(np.abs(stop.accelerations[D:]) <= a_lim + 1e-9)
    tk2 = ok(loop.tick(t + 0.02, t + 0.02), t + 0.02)
    np.testing.assert_array_equal(tk2.trajectory.positions, stop.positions[1:])  # the same stop, re-sent
    # fresh states alone do not resume; a new goal does
    t += 0.04
    q, dq, _ = loop.planner.desired(t)
    loop.on_joint_state(q, dq, t, t)
    tk = ok(loop.tick(t, t), t)
    assert loop.status == lp.HALTED_STALE and not tk.stepped and "new goal" in loop.reason
    assert loop.on_goal(np.array([0.5, 0.2, 0.45]), "world") == ""
    t += 0.02
    q, dq, _ = loop.planner.desired(t)
    loop.on_joint_state(q, dq, t, t)
    assert ok(loop.tick(t, t), t).stepped and loop.status == lp.MOVING
    # the robot found 0.2 rad away (tracking lost): the knots restart from the measured state
    t += 0.02
    q, dq, _ = loop.planner.desired(t)
    q_off = q.copy()
    q_off[0] += 0.2
    loop.on_joint_state(q_off, dq, t, t)
    tk = ok(loop.tick(t, t), t)
    assert tk.reanchored and loop.stats.reanchors == 1
    assert abs(tk.trajectory.positions[0][0] - q_off[0]) < 0.05
    # an invalid state (missing joint) is stale at once
    loop.on_bad_joint_state("JointState: missing joint(s) panda_joint7", t)
    ok(loop.tick(t + 0.02, t + 0.02), t + 0.02)
    assert "missing joint" in loop.reason
    # disabled: stop and stay idle; goals rejected meanwhile
    t += 0.04
    q, dq, _ = loop.planner.desired(t)
    loop.on_joint_state(q, dq, t, t)
    assert loop.on_goal(np.array([0.45, -0.1, 0.5]), "world") == ""
    assert ok(loop.tick(t, t), t).stepped and loop.status == lp.MOVING
    loop.set_enabled(False)
    t += 0.02
    tk = ok(loop.tick(t, t), t)
    assert loop.status == lp.IDLE and not tk.stepped
    assert "disabled" in loop.on_goal(np.array([0.45, -0.1, 0.5]), "world")
    loop.set_enabled(True)
    # a restarted robot: its clock starts again; a new grid at the measured state
    loop.on_joint_state(q0, np.zeros(7), 1.0, t + 0.02)
    tk = ok(loop.tick(1.0, t + 0.02), 1.0)
    assert loop.stats.clock_jumps == 1 and tk.trajectory.stamp < 1.0
    np.testing.assert_allclose(tk.trajectory.positions[0], q0)


def test_loop_tells_the_node_what_to_log_when_to_answer_and_for_which_time(loop: Any) -> None:
    """What the node asks the loop: the log line of a status (a halt warns; a rejection is logged
    where it happens), the robot time a tick computes for (real time: one period ahead), whether a
    lockstep state waits for its answer; and the note on a node clock far from the states' stamps."""
    from cvmpc_ros.control import loop as lp

    rt = lp.ControlLoop(loop.ctl, loop.ctl.planner(), lp.LoopConfig())
    sync = lp.ControlLoop(loop.ctl, loop.ctl.planner(), lp.LoopConfig(sync=True))
    q0 = loop.ctl.panda.config.home_q("center")
    assert rt.tick_time(5.0) == 0.0 and sync.tick_time(5.0) == 0.0 and not sync.state_waiting  # no state yet
    assert rt.status_log() == ("info", "status idle: waiting for /joint_states")
    for lo in (rt, sync):
        lo.on_joint_state(q0, np.zeros(7), 10.0, 5.0)
    assert rt.tick_time(5.01) == pytest.approx(10.01 + loop.ctl.dt) and not rt.state_waiting
    assert sync.tick_time(5.01) == 10.0 and sync.state_waiting
    sync.published(5.02)  # the answer is out: the simulation steps, no state waits
    assert not sync.state_waiting
    rt.reject("goal dropped: not finite")
    assert rt.status_log() == ("", "status rejected-goal: goal dropped: not finite")
    rt.check(5.5)  # no state for 0.5 s: stale
    severity, text = rt.status_log()
    assert severity == "warning" and text.startswith("status halted-stale-state: no new joint state for 500 ms")
    assert lp.clock_offset_note(100.0, 100.9) == "" and lp.clock_offset_note(100.0, 99.0) == ""
    assert lp.clock_offset_note(100.0, 98.5).startswith("joint states are stamped -1.5 s from this node's clock")
    assert "use_sim_time:=true" in lp.clock_offset_note(100.0, 1.7e9)


# ---------------------------------------------------------------- over DDS
class Graph:
    """The bridge and controller subprocesses and a client node in their private domain."""

    def __init__(self, dom: int, node: Any, ex: Any):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped
        from std_msgs.msg import Float64
        from trajectory_msgs.msg import JointTrajectory

        from cvmpc_ros.nodes.conversions import diagnostic_values, pose_stamped_to_arrays

        self.dom, self.node, self.ex = dom, node, ex
        self.bridge = self.start_bridge()
        self.controller = start_node(
            [*node_command("controller"), "--ros-args", "--params-file",
             str(REPO / "config" / "controller.yaml"), "-p", "sync:=true"], dom, REPO)
        self.diag: list[dict[str, str]] = []
        self.tray: list[np.ndarray] = []
        self.slip: list[float] = []
        self.cmd_stamps: list[float] = []
        self.ctl_tray: list[tuple[str, str]] = []  # (topic, frame) of /tray/* messages
        n = self.node
        def on_diag(m: DiagnosticArray) -> None:
            d = diagnostic_values(m, "controller: waiter controller")  # not the sim_bridge's
            if d:
                self.diag.append(d)

        n.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
        n.create_subscription(PoseStamped, "/sim/tray_pose",
                              lambda m: self.tray.append(pose_stamped_to_arrays(m)[0]), 50)
        n.create_subscription(Float64, "/sim/slip", lambda m: self.slip.append(m.data), 50)
        n.create_subscription(JointTrajectory, "joint_command",
                              lambda m: self.cmd_stamps.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec),
                              50)
        from geometry_msgs.msg import AccelStamped, TwistStamped

        for topic, typ in (("/tray/pose", PoseStamped), ("/tray/twist", TwistStamped),
                           ("/tray/accel", AccelStamped)):
            n.create_subscription(typ, topic, lambda m, t=topic: self.ctl_tray.append((t, m.header.frame_id)), 50)
        self.pub_goal = n.create_publisher(PoseStamped, "/goal_pose", 10)

    def start_bridge(self) -> subprocess.Popen[str]:
        return start_node([*node_command("sim_bridge"), "--ros-args", "--params-file",
                           str(REPO / "config" / "sim_bridge.yaml"), "-p", "sync:=true"], self.dom, REPO)

    def close(self) -> None:
        stop(self.controller, "controller", tail=4000)
        stop(self.bridge, "sim_bridge", tail=4000)

    def spin_until(self, cond: Callable[[], bool], timeout: float, what: str, bridge: bool = True) -> None:
        procs = {"controller": self.controller}
        if bridge:
            procs["sim_bridge"] = self.bridge
        spin_until(self.ex, cond, timeout, what, procs)

    def send_goal(self, p: tuple[float, float, float], frame: str = "world") -> None:
        from cvmpc_ros.nodes.conversions import to_pose_stamped

        msg = to_pose_stamped([0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], frame, 0.0)
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(x) for x in p)
        self.pub_goal.publish(msg)

    def wait_status(self, status: str, timeout: float, bridge: bool = True) -> dict[str, str]:
        n0 = len(self.diag)
        self.spin_until(lambda: any(d.get("status") == status for d in self.diag[n0:]), timeout,
                        f"diagnostics status '{status}' (last: {self.diag[-1] if self.diag else None})", bridge)
        return next(d for d in self.diag[n0:] if d.get("status") == status)


@pytest.fixture(scope="module")
def graph() -> Iterator[Graph]:
    dom = domain_id()
    with ros_client(dom, "test_controller_node") as (node, ex):
        g = Graph(dom, node, ex)
        try:
            g.spin_until(lambda: len(g.diag) > 0 and len(g.tray) > 0, 60.0, "the controller's first diagnostics")
            g.spin_until(lambda: g.pub_goal.get_subscription_count() > 0, 10.0,
                         "the controller's /goal_pose subscription")
            yield g
        finally:
            g.close()


@pytest.mark.ros
def test_bad_goals_rejected_and_node_keeps_running(graph: Graph) -> None:
    g = graph
    for goal, frame, word in (((math.nan, 0.0, 0.5), "world", "non-finite"),
                              ((1.5, 0.0, 0.5), "world", "outside the workspace"),
                              (GOAL, "tray", "frame"),
                              (GOAL, "", "empty frame")):
        n0 = len(g.diag)
        g.send_goal(goal, frame)

        def rejected(w: str = word, n0: int = n0) -> bool:
            return any(d["status"] == "rejected-goal" and w in d["last_rejection"] for d in g.diag[n0:])

        g.spin_until(rejected, 10.0, f"rejected-goal '{word}' (last: {g.diag[-1]})")
        assert g.diag[-1]["level"] == "1"
    n = len(g.diag)
    g.spin_until(lambda: len(g.diag) >= n + 2, 5.0, "more diagnostics")  # still alive, ~1 Hz
    assert g.controller.poll() is None
    assert int(g.diag[-1]["goals_rejected"]) >= 4


@pytest.mark.ros
def test_goal_reached_without_slip(graph: Graph) -> None:
    g = graph
    goal = np.array(GOAL)
    n_tray, n_slip, n_cmd = len(g.tray), len(g.slip), len(g.cmd_stamps)
    t0 = time.monotonic()
    g.send_goal(GOAL)
    g.wait_status("moving", 10.0)
    g.wait_status("reached", 60.0)

    def close() -> bool:
        return bool(np.linalg.norm(g.tray[-1] - goal) < TOL)

    g.spin_until(close, 5.0, "the simulated tray at the goal")
    wall = time.monotonic() - t0
    stamps = np.array(g.cmd_stamps[n_cmd:])
    sim_s = stamps[-1] - stamps[0]
    slip = max(g.slip[n_slip:])
    dist = float(np.linalg.norm(g.tray[-1] - goal))
    print(f"reached in {sim_s:.2f} s simulated ({len(stamps)} lockstep commands) / {wall:.1f} s wall; "
          f"sim tray {dist * 1e3:.1f} mm from the goal, max slip {slip * 1e3:.2f} mm, "
          f"step median {g.diag[-1]['step_ms_median']} ms")
    assert len(g.tray) > n_tray
    assert slip < TOL
    assert sim_s < 8.0
    np.testing.assert_allclose(np.diff(stamps), 0.02, atol=1e-6)  # one period per command (sim clock)
    assert {t for t, _ in g.ctl_tray} == {"/tray/pose", "/tray/twist", "/tray/accel"}
    assert {f for _, f in g.ctl_tray} == {"world"}


@pytest.mark.ros
def test_killed_bridge_halts_and_restart_resumes(graph: Graph) -> None:
    g = graph
    # self-contained (also when run alone): the controller is driving the arm when the bridge dies.
    # A goal away from the last one ('reached' or 'idle' before), so 'moving' shows it was taken
    n0 = len(g.diag)
    g.send_goal(GOAL_2)
    g.spin_until(lambda: any(d.get("status") == "moving" for d in g.diag[n0:]), 60.0,
                 "the controller driving the arm")
    alive = g.bridge.poll() is None  # it must still be running here (it answered until now)
    g.bridge.send_signal(signal.SIGKILL)
    g.bridge.wait(timeout=5)
    old_log = g.bridge.stdout.read()  # type: ignore[union-attr]
    print(f"killed sim_bridge (running before the kill: {alive}), its output:\n{old_log[-4000:]}")
    d = g.wait_status("halted-stale-state", 10.0, bridge=False)
    assert "no joint state" in d["reason"] or "no new joint state" in d["reason"], d
    assert d["level"] == "2"
    g.bridge.stdout.close()  # type: ignore[union-attr]
    g.bridge = g.start_bridge()
    p_start = g.tray[0].copy()  # the restarted bridge starts where the first one did
    # fresh states from the new bridge alone do not resume
    g.spin_until(lambda: "new goal" in g.diag[-1]["reason"], 60.0, "'waiting for a new goal'")
    assert g.diag[-1]["status"] == "halted-stale-state"
    # lockstep: a command sent before discovery matched the new bridge's subscription is lost and the
    # simulation waits for it (stale again after receive_timeout): wait until the graph shows it
    g.spin_until(lambda: any(i.node_name == "sim_bridge" for i in g.node.get_subscriptions_info_by_topic(
        "/joint_command")), 20.0, "the new sim_bridge's joint_command subscription")
    t_settle = time.monotonic() + 0.5
    g.spin_until(lambda: time.monotonic() > t_settle, 5.0, "discovery to settle")
    n_cmd, n_tray = len(g.cmd_stamps), len(g.tray)
    g.send_goal(GOAL)
    g.wait_status("moving", 10.0)

    def moved() -> bool:  # the new bridge's tray, 5 cm from the start
        return len(g.tray) > n_tray and float(np.linalg.norm(g.tray[-1] - p_start)) > 0.05

    g.spin_until(moved, 30.0, "the tray moving again")
    assert len(g.cmd_stamps) > n_cmd
    print(f"resumed: tray moved {np.linalg.norm(g.tray[-1] - p_start) * 1e3:.0f} mm toward {GOAL}")


def test_bench_realtime_period_stats() -> None:
    from cvmpc_ros.errors import InputError
    from cvmpc_ros.nodes.realtime_bench import period_stats

    t = np.cumsum(np.r_[0.0, np.full(98, 0.02), 0.05])  # 98 periods of 20 ms, one of 50 ms
    s = period_stats(t)
    assert s["n_periods"] == 99 and abs(s["median_ms"] - 20.0) < 1e-9 and abs(s["max_ms"] - 50.0) < 1e-9
    assert abs(s["share_over_limit"] - 1 / 99) < 1e-12 and s["p95_ms"] < 22.0
    with pytest.raises(InputError):
        period_stats(np.array([1.0]))
