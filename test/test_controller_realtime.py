"""The command path in real time over real DDS: sim_bridge, command_relay and controller as processes.

The rolling trajectories are built so that timing changes nothing: a message may arrive late (up
to ~50 ms after the controller's tick), jittered, or not at all, and the robot's motion is the same;
a controller that dies leaves the robot its planned, object-safe stop. This checks the outcomes of
that over DDS, with the network emulated by ``command_relay`` (up to 8 ms of random delay, every
5th message lost): three goals in sequence are each reached, with the object's slip per goal
within 2 mm of the lockstep run of the same sequence (``run_goal_sequence``) and under 1 cm; the
bridge (a Jazzy JTC) rejected nothing, none of its messages had expired at its receipt (the
bridge's least slack, on its own clock) and every message the bridge got passes the independent
JTC rules checker; a controller killed mid-motion leaves the arm at rest within 3 s
with the object where it was. And Ctrl-C ends a running controller cleanly. Nothing is timed
against a target (that is ``cvmpc bench-realtime``'s job); the machine may be busy.
"""

from __future__ import annotations

import math
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from jtc_rules import violations
from ros_helpers import domain_id, ros_client, spin_until, start_node, stop

from cvmpc_ros.nodes.processes import node_command

REPO = Path(__file__).resolve().parents[1]
#: [m] world; reached in 2.6-3.4 s each in lockstep whichever period each goal starts in (the
#: controller's time to a goal can swing by seconds with the start period on other sequences)
GOALS = ((0.55, 0.20, 0.40), (0.40, -0.15, 0.50), (0.55, 0.05, 0.55))
KILL_GOAL = (0.35, -0.30, 0.35)  # [m] the controller is killed on the way (max |dq| ~0.5 rad/s)
SLIP_AGREEMENT = 0.002  # [m] real time vs lockstep, per goal
SLIP_MAX = 0.01  # [m] per goal
BRIDGE = [*node_command("sim_bridge"), "--ros-args", "--params-file", str(REPO / "config" / "sim_bridge.yaml"),
          "-p", "sync:=false"]
# stale_timeout 0.2 s (the params file's 0.05): on this 2-core VM the simulator shares the cores with
# the controller and the test, and on a slow minute its joint-state stream stalls for 55-93 ms
# (session 12's bench-realtime runs); a stale halt then ends the goal and this test, which is about
# the relay and the lockstep agreement, not about stale detection (test_controller_node.py,
# test_hardware_safety.py check that)
CONTROLLER = [*node_command("controller"), "--ros-args", "--params-file", str(REPO / "config" / "controller.yaml"),
              "-p", "sync:=false", "-p", "controller:=mpc-friction", "-p", "stale_timeout:=0.2"]


def _lockstep_slips(goals: tuple[tuple[float, float, float], ...]) -> list[Any]:
    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.evaluation.sequence import run_goal_sequence
    from cvmpc_ros.objects import load_object
    from sim_bridge.simulator import Simulator

    obj = load_object("cube")
    ctl = make_controller("mpc-friction", obj)
    return run_goal_sequence(ctl, Simulator(obj, tracking="computed_torque"), obj,
                             [np.array(g) for g in goals], seed=ctl.mppi.config.seed, time_limit_per_goal=12.0)


def test_goal_sequence_starts_like_an_episode() -> None:
    """The lockstep reference: its first goal is exactly run_episode's, the next one is judged from
    where the first ended (slip from that goal's start, times from it)."""
    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.evaluation.episode import run_episode
    from cvmpc_ros.evaluation.sequence import run_goal_sequence
    from cvmpc_ros.objects import load_object
    from sim_bridge.simulator import Simulator

    obj = load_object("cube")
    ctl = make_controller("mpc-friction", obj)
    sim = Simulator(obj, tracking="computed_torque")
    alone = run_episode(ctl, sim, obj, np.array(GOALS[0]), seed=3).to_json()
    seq = run_goal_sequence(ctl, sim, obj, [np.array(GOALS[0]), np.array(GOALS[1])], seed=3, time_limit_per_goal=8.0)
    first = seq[0].to_json()
    alone.pop("step_ms")
    first.pop("step_ms")
    assert first == alone
    assert seq[1].reached and 0.0 < seq[1].time_s < 8.0 and 0.0 < seq[1].slip_m < SLIP_MAX
    assert seq[1].goal == list(GOALS[1])


@pytest.mark.ros
def test_realtime_sequence_through_relay_matches_lockstep_and_killed_controller_stops() -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from cvmpc_ros.nodes.conversions import (
        diagnostic_values,
        joint_state_to_arrays,
        pose_stamped_to_arrays,
        to_pose_stamped,
    )
    from cvmpc_ros.nodes.realtime_bench import GoalWatch, diag_goal_is
    from cvmpc_ros.robot.model import build_panda_model
    from sim_bridge.simulator import CLOCK_START

    panda = build_panda_model()
    names = list(panda.config.joint_names)
    dom = domain_id()
    bridge = start_node(BRIDGE, dom, REPO)
    relay = start_node([*node_command("command_relay"), "--ros-args", "-p", "max_delay:=0.008",
                        "-p", "drop_every:=5", "-p", "seed:=0"], dom, REPO)
    controller = start_node([*CONTROLLER, "-r", "joint_command:=joint_command_in"], dom, REPO)
    procs = {"sim_bridge": bridge, "command_relay": relay, "controller": controller}
    ctl_diag: list[dict[str, str]] = []
    bridge_diag: list[dict[str, str]] = []
    relay_diag: list[dict[str, str]] = []
    js: list[tuple[float, np.ndarray, np.ndarray]] = []  #: the newest joint state (stamp, q, dq)
    obj: list[tuple[float, np.ndarray]] = []  #: the newest object position on the tray (stamp, p)
    watch: list[GoalWatch] = []  #: the goal being judged
    after_kill: list[float] = []  #: the object's distance from where it was at the kill [m]
    bad: list[str] = []  #: JTC rule violations of the messages the bridge got
    status_reached: list[GoalWatch] = []  #: the goals the controller said it reached
    kill_p: list[np.ndarray] = []  #: the object's position at the kill
    n_cmd = [0]
    rt_slips: list[float] = []
    try:
        with ros_client(dom, "test_controller_realtime") as (node, ex):
            def on_diag(m: DiagnosticArray) -> None:
                for key, out in (("controller: waiter controller", ctl_diag), ("sim_bridge: simulated robot",
                                 bridge_diag), ("command_relay: network", relay_diag)):
                    d = diagnostic_values(m, key)
                    if d:
                        out.append(d)
                        if out is ctl_diag and watch and d["status"] == "reached" and diag_goal_is(d, watch[0].goal):
                            status_reached.append(watch[0])

            def on_js(m: JointState) -> None:
                q, dq, stamp = joint_state_to_arrays(m, names)
                js[:] = [(stamp, q, dq)]
                if watch:
                    watch[0].on_joint_state(stamp, q, dq)

            def on_object(m: PoseStamped) -> None:
                p, _, _, stamp = pose_stamped_to_arrays(m)
                obj[:] = [(stamp, p)]
                if watch:
                    watch[0].on_object_pose(stamp, p)
                if after_kill:
                    after_kill.append(float(np.linalg.norm(p - kill_p[0])))

            def on_command(m: JointTrajectory) -> None:  # what the bridge gets (after the relay)
                n_cmd[0] += 1
                # every rule but expiry, which only the bridge can judge (at its own receipt: this
                # process may get a message late when the CPU is busy); it reports its least slack
                bad.extend(f"message {n_cmd[0]}: {v}" for v in violations(m, names, -math.inf))

            node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
            node.create_subscription(JointState, "/joint_states", on_js, 50)
            node.create_subscription(PoseStamped, "/sim/object_pose", on_object, 50)
            node.create_subscription(JointTrajectory, "joint_command", on_command, 50)
            pub = node.create_publisher(PoseStamped, "/goal_pose", 10)
            spin_until(ex, lambda: bool(ctl_diag and js and obj and bridge_diag) and pub.get_subscription_count() > 0
                       and n_cmd[0] > 10, 120.0, "the nodes up and commands through the relay", procs)
            t_start = time.monotonic()
            for g in GOALS:
                w = GoalWatch(np.array(g), panda, t_start=js[0][0], p_start=obj[0][1].copy(), clock_start=CLOCK_START)
                watch[:] = [w]
                pub.publish(to_pose_stamped(list(g), [1.0, 0.0, 0.0, 0.0], "world", 0.0))
                spin_until(ex, lambda w=w: w.settled and any(x is w for x in status_reached),  # type: ignore[misc]
                           40.0, f"goal {g} reached (tray {w.dist * 1e3:.0f} mm away; controller: {ctl_diag[-1]})",
                           procs)
                rt_slips.append(w.slip_max)
            t_goals = time.monotonic() - t_start

            # killed mid-motion: the robot runs the last plan and its braking tail to rest
            watch.clear()
            pub.publish(to_pose_stamped(list(KILL_GOAL), [1.0, 0.0, 0.0, 0.0], "world", 0.0))
            spin_until(ex, lambda: float(np.max(np.abs(js[0][2]))) > 0.3, 20.0, "the arm moving to the 4th goal",
                       procs)
            controller.send_signal(signal.SIGKILL)
            controller.wait(timeout=10)
            del procs["controller"]
            t_kill = time.monotonic()
            dq_kill = float(np.max(np.abs(js[0][2])))
            kill_p.append(obj[0][1].copy())
            after_kill.append(0.0)
            spin_until(ex, lambda: float(np.max(np.abs(js[0][2]))) < 1e-3, 3.0,
                       f"the arm at rest after the kill (max |dq| {float(np.max(np.abs(js[0][2]))):.4f} rad/s)", procs)
            t_rest = time.monotonic() - t_kill
            t_end = time.monotonic() + 0.5  # resting: the object stays
            n = len(bridge_diag)
            while time.monotonic() < t_end or len(bridge_diag) == n:
                assert time.monotonic() < t_end + 3.0, "no bridge diagnostics after the kill"
                ex.spin_once(timeout_sec=0.05)
            b = bridge_diag[-1]
            r = relay_diag[-1] if relay_diag else {}
            print(f"real time: goals in {t_goals:.1f} s, slips {[round(s * 1e3, 2) for s in rt_slips]} mm; "
                  f"{n_cmd[0]} commands through the relay ({r}); bridge {b}; killed at max |dq| {dq_kill:.2f} "
                  f"rad/s, at rest {t_rest:.2f} s later, slip since {max(after_kill) * 1e3:.3f} mm; "
                  f"controller's last diagnostics {ctl_diag[-1]}")
            assert not bad, bad[:10]
            assert n_cmd[0] > 100
            assert int(b["rejected"]) == 0, b
            # stamped (JTC start times), and none expired at the bridge's receipt, however late
            assert float(b["min_time_left_ms"]) > 0.0, b
            assert int(r.get("dropped", "1")) > 0, r  # the relay did drop messages
            assert max(after_kill) < 0.002
            assert bridge.poll() is None and relay.poll() is None
    finally:
        stop(controller, "controller", tail=3000)
        stop(relay, "command_relay", tail=1500)
        stop(bridge, "sim_bridge", tail=3000)
    # the same sequence in lockstep (after the nodes are gone: the CPU is free for them above)
    ref = _lockstep_slips(GOALS)
    print(f"lockstep: {[(r.reached, round(r.time_s, 2), round(r.slip_m * 1e3, 2)) for r in ref]}")
    for g, s_rt, r in zip(GOALS, rt_slips, ref, strict=True):
        assert r.reached, (g, r)
        assert s_rt < SLIP_MAX, (g, s_rt)
        assert abs(s_rt - r.slip_m) < SLIP_AGREEMENT, (g, s_rt, r.slip_m)


@pytest.mark.ros
def test_sigint_stops_a_running_controller_cleanly() -> None:
    from geometry_msgs.msg import PoseStamped
    from trajectory_msgs.msg import JointTrajectory

    from cvmpc_ros.nodes.conversions import to_pose_stamped

    dom = domain_id()
    bridge = start_node(BRIDGE, dom, REPO)
    controller = start_node(CONTROLLER, dom, REPO)
    procs = {"sim_bridge": bridge, "controller": controller}
    speeds: list[float] = []
    try:
        with ros_client(dom, "test_controller_sigint") as (node, ex):
            def on_command(m: JointTrajectory) -> None:
                speeds.append(max(float(np.max(np.abs(p.velocities))) for p in m.points))

            node.create_subscription(JointTrajectory, "joint_command", on_command, 50)
            pub = node.create_publisher(PoseStamped, "/goal_pose", 10)
            spin_until(ex, lambda: len(speeds) > 10 and pub.get_subscription_count() > 0, 120.0,
                       "the controller's commands", procs)
            pub.publish(to_pose_stamped(list(GOALS[0]), [1.0, 0.0, 0.0, 0.0], "world", 0.0))
            spin_until(ex, lambda: speeds[-1] > 0.05, 20.0, "the controller driving to the goal", procs)
            controller.send_signal(signal.SIGINT)
            rc = controller.wait(timeout=20)
    finally:
        out = stop(controller, "controller")
        stop(bridge, "sim_bridge", tail=2000)
    assert rc == 0, out
    assert "Traceback" not in out and "ERROR" not in out, out
