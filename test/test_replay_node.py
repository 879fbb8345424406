"""The replay node over real DDS: a bag written with BagWriter comes back in order, at 1/rate
of its recorded inter-arrival times; usage errors exit before ROS starts."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ros_helpers import domain_id, ros_client, spin_until, start_node, stop

from cvmpc_ros.nodes.processes import node_command

REPO = Path(__file__).resolve().parents[1]
RATE = 2.0
#: [s] recorded gaps between consecutive messages (irregular on purpose)
GAPS = [0.05, 0.15, 0.1, 0.3, 0.05, 0.2, 0.1, 0.1, 0.25, 0.05, 0.1, 0.15, 0.2, 0.05, 0.1]
TOL = 0.04  # [s] per inter-arrival time (two shared cores, DDS and two executors in the loop)


def _replay_cmd() -> list[str]:
    return node_command("replay")


def _write_bag(path: Path) -> list[tuple[str, int, float]]:
    """Alternating /joint_states and /sim/slip at the GAPS; returns (topic, log_ns, value)."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from cvmpc_ros.bags.format import TOPICS
    from cvmpc_ros.bags.writer import BagWriter

    t = 1_000_000_000_000  # [ns] log times far from 0 (they are relative on playback)
    out = []
    with BagWriter(path, episode={"source": "test"}) as w:
        for k, gap in enumerate([0.0, *GAPS]):
            t += round(gap * 1e9)
            if k % 2 == 0:
                topic, msg = "/joint_states", JointState(name=["j"], position=[float(k)])
            else:
                topic, msg = "/sim/slip", Float64(data=float(k))
            w.write(topic, TOPICS[topic], serialize_message(msg), t)
            out.append((topic, t, float(k)))
    return out


def test_usage_errors_exit_before_ros(tmp_path: Path) -> None:
    r = subprocess.run([*_replay_cmd(), str(tmp_path / "missing.mcap")], capture_output=True, text=True,
                       timeout=60, cwd=REPO)
    assert r.returncode == 2 and "missing.mcap" in r.stderr, r.stderr
    r = subprocess.run([*_replay_cmd(), "x.mcap", "--rate", "0"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--rate" in r.stderr


@pytest.mark.ros
def test_replay_keeps_order_and_scaled_timing(tmp_path: Path) -> None:
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    bag = tmp_path / "ep.mcap"
    sent = _write_bag(bag)
    dom = domain_id()
    got: list[tuple[str, float, float]] = []  # (topic, arrival monotonic, value)
    with ros_client(dom, "test_replay") as (node, ex):
        def on(topic: str) -> Any:
            return lambda m: got.append((topic, time.monotonic(), float(m.position[0] if topic == "/joint_states"
                                                                        else m.data)))

        node.create_subscription(JointState, "/joint_states", on("/joint_states"), 100)
        node.create_subscription(Float64, "/sim/slip", on("/sim/slip"), 100)
        proc = start_node([*_replay_cmd(), str(bag), "--rate", str(RATE), "--wait-subscribers", "20"], dom, tmp_path)
        try:
            spin_until(ex, lambda: len(got) >= len(sent), 40.0, "all replayed messages", period=0.002)
            assert proc.wait(timeout=10) == 0
        finally:
            stop(proc, "replay")

    assert [(t, v) for t, _, v in got] == [(t, v) for t, _, v in sent], "order or content differs"
    want = np.diff([ns for _, ns, _ in sent]) * 1e-9 / RATE
    have = np.diff([t for _, t, _ in got])
    err = have - want
    total = (got[-1][1] - got[0][1]) - want.sum()
    print(f"replay --rate {RATE:g}: inter-arrival error max {np.abs(err).max() * 1e3:.1f} ms, "
          f"mean {err.mean() * 1e3:+.1f} ms; total duration error {total * 1e3:+.1f} ms of {want.sum():.3f} s")
    assert np.abs(err).max() < TOL, err
    assert abs(total) < 0.03  # the schedule is absolute: errors do not accumulate


@pytest.mark.ros
def test_replay_topics_filter_and_loop(tmp_path: Path) -> None:
    """--topics plays only those; --loop starts over until SIGINT, which exits 0."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    bag = tmp_path / "ep.mcap"
    slips = [v for t, _, v in _write_bag(bag) if t == "/sim/slip"]
    dom = domain_id()
    got_slip: list[float] = []
    got_js: list[Any] = []
    with ros_client(dom, "test_replay_loop") as (node, ex):
        node.create_subscription(JointState, "/joint_states", got_js.append, 100)
        def on_slip(m: Float64) -> None:
            got_slip.append(m.data)

        node.create_subscription(Float64, "/sim/slip", on_slip, 100)
        proc = start_node([*_replay_cmd(), str(bag), "--rate", "10", "--topics", "/sim/slip", "--loop",
                           "--wait-subscribers", "20"], dom, tmp_path)
        try:
            # no timeout assertion: after 40 s the checks below decide on what came
            t_end = time.monotonic() + 40.0
            while len(got_slip) < 2 * len(slips) + 1 and time.monotonic() < t_end:
                assert proc.poll() is None, "replay --loop exited by itself"
                ex.spin_once(timeout_sec=0.01)
            proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=10) == 0
        finally:
            stop(proc, "replay")
    assert got_slip[: 2 * len(slips)] == slips + slips
    assert not got_js
