"""Demonstrations on the real robot, played against the real simulator with the /sim topics hidden.

The graph: ``sim_bridge`` (lockstep, MuJoCo, an icy cube: mu 0.1) stands in for the arm; the hasty
demonstrator (``controller`` node, _demonstrator-hasty, believing mu 0.6) drives it; the
``demonstrator`` runs with ``source:=operator`` and the ``recorder`` with ``source:=operator``,
both with every ``/sim/*`` topic remapped away, so all they know is ``/joint_states``, the
controller's topics and the operator's services. The operator is this test's rclpy node: it
confirms the object is placed (``/demonstrator/object_placed``) and watches the simulator's
ground truth, calling ``/demonstrator/mark_slip`` a fixed reaction time (0.3 s of robot time)
after the slip crossed 2 cm. A second recorder (``truth_recorder``) records the ground truth
beside it. ``cvmpc label --source operator --reaction-delay 0.3`` on the operator's bag must then
put the slip label within one control period (20 ms) of the ground-truth label
(``cvmpc label --source sim`` on the truth bag). Bags are read back with rosbags.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ros_helpers import domain_id, ros_client, spin_until, start_node, stop

from cvmpc_ros.bags.format import EVENT_SLIP, EVENT_START, EVENT_STOP, EVENT_TOPIC, TRAY_TOPICS
from cvmpc_ros.cli.main import main as cvmpc
from cvmpc_ros.learning.dataset import TransitionDataset
from cvmpc_ros.nodes.processes import node_command

REPO = Path(__file__).resolve().parents[1]
DELAY = 0.3  # [s] the scripted operator's reaction time (robot clock)
PERIOD = 0.02  # [s] control period
HIDE = ["-r", "/sim/slip:=/hidden/slip", "-r", "/sim/tray_pose:=/hidden/tray_pose",
        "-r", "/sim/object_pose:=/hidden/object_pose"]


def _slip_state_time(ds: TransitionDataset, t_ns: np.ndarray, states: np.ndarray) -> float:
    """[s] stamp of the slip transition's next state, found among the truth bag's tray states."""
    k = np.flatnonzero(ds.c > 0)
    assert k.size == 1, f"expected one slip transition, got {k.size}"
    x_next = ds.x_next[k[0]]
    rows = np.flatnonzero(np.all(states.astype(np.float32) == x_next, axis=1))
    assert rows.size >= 1, "the labelled state is not among the truth bag's tray states"
    return float(t_ns[rows[0]]) * 1e-9


@pytest.mark.ros
def test_operator_marks_label_like_the_ground_truth(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    from rosbags.highlevel import AnyReader
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64
    from std_srvs.srv import SetBool, Trigger

    from cvmpc_ros.bags.episodes import tray_states
    from cvmpc_ros.bags.reader import read_bag

    t_start = time.monotonic()
    obj = tmp_path / "icy_cube.yaml"
    obj.write_text("name: icy_cube\nshape: box\nsize: [0.05, 0.05, 0.05]\nmass: 0.05\nmu: 0.1\n")
    ctrl = str(REPO / "config" / "controllers" / "_demonstrator-hasty.yaml")
    sim_time = ["-p", "use_sim_time:=true"]
    dom = domain_id()
    specs = {
        "sim_bridge": [*node_command("sim_bridge"), "--ros-args", "-p", "sync:=true", "-p", f"object:={obj}"],
        "controller": [*node_command("controller"), "--ros-args", "-p", f"controller:={ctrl}", "-p", f"object:={obj}",
                       "-p", "mu:=0.6", "-p", "sync:=true", *sim_time],
        "recorder": [*node_command("recorder"), "--ros-args", "-p", "source:=operator",
                     "-p", f"output_dir:={tmp_path / 'op'}", *sim_time, *HIDE],
        "truth_recorder": [*node_command("recorder"), "--ros-args", "-r", "__node:=truth_recorder",
                           "-p", f"output_dir:={tmp_path / 'truth'}", "-p", "auto_start:=true",
                           "-p", "topics:=[/sim/slip, /tray/pose, /tray/twist, /tray/accel]", *sim_time],
    }
    procs: dict[str, subprocess.Popen[str]] = {}
    outputs: dict[str, str] = {}
    st: dict[str, Any] = {"clock": None, "t_cross": None, "armed": False, "placed": None, "mark": None}
    try:
        for name, cmd in specs.items():
            procs[name] = start_node(cmd, dom, tmp_path)
        with ros_client(dom, "scripted_operator") as (node, ex):
            def on_clock(m: Any) -> None:
                st["clock"] = m.clock.sec + 1e-9 * m.clock.nanosec

            def on_slip(m: Any) -> None:  # the operator's eyes: the simulator's ground truth
                if st["t_cross"] is None and m.data > 0.02 and st["clock"] is not None:
                    st["t_cross"] = st["clock"]

            node.create_subscription(Clock, "/clock", on_clock, 10)
            node.create_subscription(Float64, "/sim/slip", on_slip, 10)
            enable = node.create_client(SetBool, "/controller/enable")
            placed = node.create_client(Trigger, "/demonstrator/object_placed")
            mark = node.create_client(Trigger, "/demonstrator/mark_slip")
            stop_truth = node.create_client(Trigger, "/truth_recorder/stop_episode")
            spin_until(ex, enable.service_is_ready, 40.0, "the controller (its ~/enable)", procs)
            t_ready = time.monotonic()
            procs["demonstrator"] = start_node(
                [*node_command("demonstrator"), "--ros-args", "-p", "source:=operator", "-p", "episodes:=1",
                 "-p", "seed:=5", "-p", f"object:={obj}", "-p", f"controller:={ctrl}", "-p", "time_limit:=3.0",
                 "-p", "slip_grace:=0.5", *sim_time, *HIDE], dom, tmp_path)
            demo = procs["demonstrator"]
            t_poll = 0.0
            while demo.poll() is None:
                assert time.monotonic() - t_start < 120.0, "the operator episode took too long"
                ex.spin_once(timeout_sec=0.005)
                now = time.monotonic()
                fut = st["placed"]
                if fut is not None and fut.done() and fut.result() is not None and fut.result().success:
                    st["armed"] = True  # the object is placed: the episode starts
                elif not st["armed"] and placed.service_is_ready() and now > t_poll:
                    st["placed"], t_poll = placed.call_async(Trigger.Request()), now + 0.25
                if st["t_cross"] is not None and st["mark"] is None and st["clock"] >= st["t_cross"] + DELAY - 1e-6:
                    st["mark_clock"] = st["clock"]
                    st["mark"] = mark.call_async(Trigger.Request())
            spin_until(ex, stop_truth.service_is_ready, 10.0, "the truth recorder")
            fut = stop_truth.call_async(Trigger.Request())
            spin_until(ex, fut.done, 10.0, "the truth recorder's stop_episode")
            assert st["mark"] is not None and st["mark"].done() and st["mark"].result().success, st
            print(f"slip crossed 2 cm at {st['t_cross']:.3f} s (robot clock), marked at {st['mark_clock']:.3f} s; "
                  f"startup {t_ready - t_start:.1f} s, episode {time.monotonic() - t_ready:.1f} s wall")
    finally:
        for name, p in procs.items():
            outputs[name] = stop(p, name, tail=3000)
    assert procs["demonstrator"].returncode == 0, outputs["demonstrator"]
    assert "episode 1/1: slip" in outputs["demonstrator"] and "slip marked" in outputs["demonstrator"]

    op_bags = sorted((tmp_path / "op").glob("*.mcap"))
    truth_bags = sorted((tmp_path / "truth").glob("*.mcap"))
    assert len(op_bags) == 1 and len(truth_bags) == 1
    with AnyReader([op_bags[0]]) as r:  # an independent reader: no ground truth in the operator's bag
        topics = {c.topic for c in r.connections}
        conn = [c for c in r.connections if c.topic == EVENT_TOPIC]
        kinds = [r.deserialize(raw, c.msgtype).frame_id for c, _, raw in r.messages(connections=conn)]
    assert not any(t.startswith(("/sim", "/hidden")) for t in topics), topics
    assert set(TRAY_TOPICS) | {"/joint_states", "/joint_command", "/goal_pose", EVENT_TOPIC} <= topics, topics
    assert kinds == [EVENT_START, EVENT_SLIP, EVENT_STOP], kinds
    assert read_bag(op_bags[0]).metadata["cvmpc_episode"]["source"] == "operator"

    truth, op, late = tmp_path / "truth.npz", tmp_path / "op.npz", tmp_path / "late.npz"
    assert cvmpc(["label", str(truth_bags[0]), "-o", str(truth), "--source", "sim"]) == 0
    assert cvmpc(["label", str(op_bags[0]), "-o", str(op), "--source", "operator",
                  "--reaction-delay", str(DELAY)]) == 0
    assert cvmpc(["label", str(op_bags[0]), "-o", str(late), "--source", "operator"]) == 0
    t_ns, states = tray_states(read_bag(truth_bags[0]))
    t_truth = _slip_state_time(TransitionDataset.load(truth), t_ns, states)
    t_op = _slip_state_time(TransitionDataset.load(op), t_ns, states)
    t_late = _slip_state_time(TransitionDataset.load(late), t_ns, states)
    print(f"slip label: ground truth {t_truth:.3f} s, operator (reaction delay {DELAY} s) {t_op:.3f} s "
          f"({(t_op - t_truth) * 1e3:+.0f} ms), operator uncorrected {t_late:.3f} s")
    assert abs(t_op - t_truth) <= PERIOD + 1e-6
    assert t_late - t_truth > DELAY - 2 * PERIOD  # without the correction the label is a reaction time late
