"""command_relay: the emulated network hop between the controller and the robot.

The schedule (which message is dropped, each one's seeded delay) without ROS; over real DDS: every
message but the dropped ones comes through, none before its delay is over, in the order of their
due times (reordered where the delays say so), the counters on /diagnostics agree, a bad parameter
is one line and exit 2, Ctrl-C is a clean exit 0. Nothing is timed against a target: the upper bound
on the delay is loose (the machine may be busy).
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest
from ros_helpers import domain_id, ros_client, spin_until, start_node, stop

from cvmpc_ros.errors import ConfigError
from cvmpc_ros.evaluation.network import MAX_RECEIPT_AGE, RelayQueue, receipt_time
from cvmpc_ros.nodes.processes import node_command
from cvmpc_ros.nodes.relay_node import RelaySchedule

REPO = Path(__file__).resolve().parents[1]


def test_schedule_drops_every_nth_and_repeats_its_delays() -> None:
    first = RelaySchedule(0.008, 5, seed=3).next()
    s1, s2 = RelaySchedule(0.008, 5, seed=3), RelaySchedule(0.008, 5, seed=3)
    d1 = [s1.next() for _ in range(20)]
    d2 = [s2.next() for _ in range(20)]
    assert d1 == d2 and d1[0] == first
    assert [i for i, d in enumerate(d1) if d is None] == [4, 9, 14, 19]  # the 5th, 10th, ...
    kept = [d for d in d1 if d is not None]
    assert all(0.0 <= d <= 0.008 for d in kept) and len(set(kept)) == len(kept)
    assert RelaySchedule(0.008, 5, seed=4).next() != d1[0]
    # drop_every 0 keeps everything; the n-th message gets the n-th draw whatever is dropped
    s0 = RelaySchedule(0.008, 0, seed=3)
    d0 = [s0.next() for _ in range(20)]
    assert None not in d0 and [x for x, y in zip(d0, d1, strict=True) if y is not None] == kept
    assert RelaySchedule(0.0, 1, seed=0).next() is None
    for bad in ((-0.001, 5), (float("nan"), 5), (float("inf"), 5), (0.008, -1)):
        with pytest.raises(ConfigError):
            RelaySchedule(bad[0], int(bad[1]), seed=0)


def test_queue_sends_by_due_time_and_counts_drops_reorders_and_lateness() -> None:
    """On a fake clock: each message is due at its receipt plus its seeded delay, the earliest leaves
    first even if it came later (reordered), every n-th is dropped; the counters and the lateness
    percentiles are the diagnostics'."""
    sched = RelaySchedule(0.05, 3, seed=1)
    q = RelayQueue(sched, late_window=4)
    assert q.next_due() is None and len(q) == 0
    ref = RelaySchedule(0.05, 3, seed=1)
    delays = [ref.next() for _ in range(6)]
    kept = []
    for k, delay in enumerate(delays):  # a message every 10 ms
        assert q.push(f"m{k}".encode(), 0.01 * k) == (delay is not None)
        if delay is not None:
            kept.append((0.01 * k + delay, k))
    assert (q.received, q.dropped, len(q)) == (6, 2, 4)
    assert q.next_due() == min(kept)[0]
    order = []
    while len(q):
        due, seq, data = q.pop()
        assert data == f"m{seq}".encode()
        q.sent(due, seq, due + 0.001 * (seq + 1))  # each leaves (seq + 1) ms late
        order.append(seq)
    assert order == [seq for _, seq in sorted(kept)]
    assert q.reordered == sum(1 for i, s in enumerate(order) if s < max(order[:i], default=-1)) > 0
    diag = q.diagnostic_values()
    assert [diag[k] for k in ("received", "forwarded", "dropped", "pending", "drop_every")] == [6, 4, 2, 0, 3]
    assert diag["max_delay_ms"] == 50.0
    worst = max(1.0 * (s + 1) for s in order)
    assert diag["send_late_ms_max"] == pytest.approx(worst) and diag["send_late_ms_p95"] == diag["send_late_ms_max"]
    assert RelayQueue(RelaySchedule(0.0, 0, 0)).diagnostic_values()["send_late_ms_p95"] == 0.0


def test_queue_counts_a_reordering_when_a_later_message_leaves_first() -> None:
    q = RelayQueue(RelaySchedule(0.0, 0, seed=0))  # no delay: due at receipt
    q.push(b"a", 1.0)
    q.push(b"b", 0.5)  # received later (seq 1) but its receipt stamp is earlier
    first, second = q.pop(), q.pop()
    assert (first[1], second[1]) == (1, 0)
    q.sent(first[0], first[1], 1.0)
    q.sent(second[0], second[1], 1.0)
    assert q.reordered == 1 and q.forwarded == 2


def test_receipt_time_trusts_the_middleware_stamp_up_to_its_age_limit() -> None:
    now, sys_now = 100.0, 1_700_000_000.0
    assert receipt_time(now, 0, sys_now) == now, "no stamp: now"
    assert receipt_time(now, int((sys_now - 0.004) * 1e9), sys_now) == pytest.approx(now - 0.004, abs=1e-6)
    assert receipt_time(now, int((sys_now - 1.0) * 1e9), sys_now) == pytest.approx(now - MAX_RECEIPT_AGE)
    assert receipt_time(now, int((sys_now + 1.0) * 1e9), sys_now) == now, "never in the future"


@pytest.mark.ros
def test_relay_delays_drops_and_reorders_over_dds() -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from cvmpc_ros.nodes.conversions import diagnostic_values

    max_delay, drop, seed, n, period = 0.3, 5, 7, 30, 0.02
    dom = domain_id()
    relay = start_node([*node_command("command_relay"), "--ros-args", "-p", f"max_delay:={max_delay}",
                        "-p", f"drop_every:={drop}", "-p", f"seed:={seed}"], dom, REPO)
    sched = RelaySchedule(max_delay, drop, seed)
    expected = [sched.next() for _ in range(n)]  # the delay of each message, None: dropped
    sent: dict[int, float] = {}
    got: list[tuple[int, float]] = []  #: (message number, arrival time)
    diags: list[dict[str, str]] = []
    try:
        with ros_client(dom, "test_relay") as (node, ex):
            def on_out(m: JointTrajectory) -> None:
                got.append((int(m.header.stamp.sec), time.monotonic()))

            node.create_subscription(JointTrajectory, "joint_command", on_out, 50)
            node.create_subscription(DiagnosticArray, "/diagnostics",
                                     lambda m: diags.append(diagnostic_values(m, "command_relay: network")), 10)
            pub = node.create_publisher(JointTrajectory, "joint_command_in", 10)
            spin_until(ex, lambda: pub.get_subscription_count() > 0 and node.count_publishers("joint_command") > 0,
                       30.0, "the relay's topics", {"command_relay": relay})
            t_end = time.monotonic() + 0.5  # the relay's side of the matching
            while time.monotonic() < t_end:
                ex.spin_once(timeout_sec=0.05)
            t_next = time.monotonic()
            for i in range(n):
                while time.monotonic() < t_next:
                    ex.spin_once(timeout_sec=max(0.0, t_next - time.monotonic()))
                msg = JointTrajectory(joint_names=["j"], points=[JointTrajectoryPoint(positions=[float(i)])])
                msg.header.stamp.sec = i
                sent[i] = time.monotonic()
                pub.publish(msg)
                t_next += period
            kept = [i for i, d in enumerate(expected) if d is not None]
            spin_until(ex, lambda: len(got) >= len(kept), 10.0, f"{len(kept)} forwarded messages (got {len(got)})",
                       {"command_relay": relay})
            spin_until(ex, lambda: any(d and int(d["received"]) == n for d in diags), 5.0,
                       "the relay's diagnostics counting every message")
            assert sorted(i for i, _ in got) == kept  # every 5th dropped, nothing else lost or doubled
            extra = sorted((t - sent[i] - (expected[i] or 0.0)) * 1e3 for i, t in got)
            print(f"relay: arrival - publish - scheduled delay: median {extra[len(extra) // 2]:.2f} ms, "
                  f"max {extra[-1]:.2f} ms")
            for i, t in got:
                delay = t - sent[i]
                d = expected[i]
                assert d is not None
                assert delay >= d - 2e-3, f"message {i} left early: {delay * 1e3:.1f} ms < its {d * 1e3:.1f} ms"
                assert delay <= d + 0.25, f"message {i}: {delay * 1e3:.1f} ms for a {d * 1e3:.1f} ms delay"
            # sent at their due times, not in their arrival order: due times 20 ms apart with delays up
            # to 300 ms reorder them
            due = {i: sent[i] + d for i, d in enumerate(expected) if d is not None}
            order = [i for i, _ in got]
            assert order != sorted(order)
            far = [(a, b) for a in kept for b in kept if due[b] - due[a] > 0.03]  # clear of the jitter
            pos = {i: k for k, i in enumerate(order)}
            assert all(pos[a] < pos[b] for a, b in far)
            d = next(d for d in reversed(diags) if d and int(d["received"]) == n)
            assert (int(d["forwarded"]), int(d["dropped"])) == (len(kept), n - len(kept)), d
            assert int(d["reordered"]) > 0 and int(d["pending"]) == 0, d
    finally:
        out = stop(relay, "command_relay")
    assert relay.returncode == 0 and "Traceback" not in out, out


@pytest.mark.ros
def test_relay_bad_parameter_exits_2() -> None:
    r = subprocess.run([*node_command("command_relay"), "--ros-args", "-p", "drop_every:=-1"], cwd=REPO,
                       capture_output=True, text=True, timeout=60,
                       env={**os.environ, "ROS_DOMAIN_ID": str(domain_id()),
                            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    assert r.returncode == 2, r.stderr
    assert "drop_every" in r.stderr and "Traceback" not in r.stderr


def test_relay_help_lists_topics_and_parameters() -> None:
    r = subprocess.run([*node_command("command_relay"), "--help"], cwd=REPO, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and "usage" in r.stdout
    for word in ("joint_command_in", "joint_command", "/diagnostics", "max_delay", "drop_every", "seed"):
        assert word in r.stdout
