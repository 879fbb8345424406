"""The sim_bridge node over real DDS: lockstep commands, /joint_states, /sim/slip and ~/reset.

The node runs as a subprocess in sync (lockstep) mode on a private ROS_DOMAIN_ID with discovery
limited to localhost; this process talks to it through its own rclpy context in the same domain.
"""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ros_helpers import domain_id, ros_client, spin_until, start_node, stop

from cvmpc_ros.nodes.processes import node_command
from cvmpc_ros.robot.config import load_panda_config

REPO = Path(__file__).resolve().parents[1]
PERIOD = 0.02  # [s] control period of config/sim.yaml
N_MOVE = 25  # commands of the joint-1 motion
N_HOLD = 5  # commands holding its end
DELTA = 0.05  # [rad] joint-1 motion
TRACK_TOL = 0.005  # [rad] |q1 - target| after the motion and the hold


def _bridge_cmd() -> list[str]:
    return node_command("sim_bridge")


def test_help_exits_zero_and_lists_topics() -> None:
    r = subprocess.run([*_bridge_cmd(), "--help"], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert r.returncode == 0, r.stderr
    for word in ("joint_command", "/joint_states", "/sim/slip", "~/reset", "sync", "command_timeout"):
        assert word in r.stdout


def _min_jerk(k: int, n: int) -> tuple[float, float, float]:
    """Position fraction, velocity [1/s] and acceleration [1/s^2] of a min-jerk 0->1 over n periods."""
    tt = n * PERIOD
    s = min(max(k / n, 0.0), 1.0)
    return (10 * s**3 - 15 * s**4 + 6 * s**5,
            (30 * s**2 - 60 * s**3 + 30 * s**4) / tt,
            (60 * s - 180 * s**2 + 120 * s**3) / tt**2)


@pytest.fixture
def ros(request: pytest.FixtureRequest) -> Iterator[dict[str, Any]]:
    """A sim_bridge subprocess (``request.param``: sync) and an rclpy node in its private domain."""
    sync = bool(request.param)
    dom = domain_id()  # each test its own domain
    proc = start_node([*_bridge_cmd(), "--ros-args", "-p", f"sync:={str(sync).lower()}"], dom, REPO)
    try:
        with ros_client(dom, "test_sim_bridge") as (node, ex):
            yield {"proc": proc, "node": node, "ex": ex}
    finally:
        stop(proc, "sim_bridge")


def _spin_until(ros: dict[str, Any], cond: Callable[[], bool], timeout: float, what: str) -> None:
    spin_until(ros["ex"], cond, timeout, what, {"sim_bridge": ros["proc"]})


@pytest.mark.ros
@pytest.mark.parametrize("ros", [True], indirect=True)
def test_lockstep_commands_slip_and_reset(ros: dict[str, Any]) -> None:
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory

    from cvmpc_ros.nodes.conversions import joint_state_to_arrays, to_joint_trajectory

    cfg = load_panda_config()
    names = list(cfg.joint_names)
    home = cfg.home_q("center")
    node = ros["node"]
    states: list[tuple[np.ndarray, np.ndarray, float, list[str]]] = []
    slips: list[float] = []

    def on_js(m: JointState) -> None:
        q, dq, t = joint_state_to_arrays(m, names)
        states.append((q, dq, t, list(m.name)))

    node.create_subscription(JointState, "/joint_states", on_js, 10)
    node.create_subscription(Float64, "/sim/slip", lambda m: slips.append(m.data), 10)
    pub = node.create_publisher(JointTrajectory, "joint_command", 10)
    reset = node.create_client(Trigger, "/sim_bridge/reset")

    # the idle beacon (2 Hz, sync mode) gives the first state; then wait for the command subscriber
    _spin_until(ros, lambda: len(states) > 0, 30.0, "the first /joint_states")
    _spin_until(ros, lambda: pub.get_subscription_count() > 0, 10.0, "sim_bridge's joint_command subscription")
    q0, _, t0, names0 = states[-1]
    assert names0 == names
    np.testing.assert_allclose(q0, home, atol=1e-9)

    stamps = []
    for k in range(1, N_MOVE + N_HOLD + 1):
        s, ds, dds = _min_jerk(k, N_MOVE)
        q, dq, ddq = home.copy(), np.zeros(7), np.zeros(7)
        q[0] += DELTA * s
        dq[0] = DELTA * ds
        ddq[0] = DELTA * dds
        t_prev = states[-1][2]
        pub.publish(to_joint_trajectory(q, dq, ddq, names, stamp=t_prev + PERIOD))
        def newer(t_prev: float = t_prev) -> bool:
            return states[-1][2] > t_prev + 1e-6

        _spin_until(ros, newer, 10.0, f"the state after command {k}")
        stamps.append(states[-1][2])

    # exactly one period per command
    np.testing.assert_allclose(np.diff([t0, *stamps]), PERIOD, atol=1e-6)
    q_end = states[-1][0]
    assert abs(q_end[0] - (home[0] + DELTA)) < TRACK_TOL, f"joint 1 at {q_end[0] - home[0]:.4f} rad of {DELTA}"
    np.testing.assert_allclose(q_end[1:], home[1:], atol=TRACK_TOL)
    _spin_until(ros, lambda: len(slips) >= N_MOVE + N_HOLD, 5.0, "/sim/slip")
    print(f"joint-1 error {q_end[0] - home[0] - DELTA:+.2e} rad, others max {np.abs(q_end[1:] - home[1:]).max():.2e} "
          f"rad, max slip {max(slips):.2e} m")
    assert max(slips) < 1e-3, f"slip {max(slips) * 1e3:.3f} mm"

    # ~/reset puts joint 1 back (and the clock keeps counting)
    assert reset.wait_for_service(timeout_sec=10.0)
    fut = reset.call_async(Trigger.Request())
    _spin_until(ros, fut.done, 10.0, "the ~/reset response")
    assert fut.result().success, fut.result().message
    n = len(states)
    _spin_until(ros, lambda: len(states) > n, 5.0, "a state after the reset")
    q_r, dq_r, t_r, _ = states[-1]
    np.testing.assert_allclose(q_r, home, atol=1e-9)
    np.testing.assert_allclose(dq_r, 0.0, atol=1e-12)
    assert t_r >= stamps[-1]


@pytest.mark.ros
@pytest.mark.parametrize("ros", [False], indirect=True)
def test_real_time_drops_bad_commands_and_brakes_after_timeout(ros: dict[str, Any]) -> None:
    """Real time: 500 Hz joint states and markers; invalid commands are dropped; a single moving
    command is reached, coasted for command_timeout (0.1 s) and then braked to rest within the
    acceleration limits."""
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory
    from visualization_msgs.msg import MarkerArray

    from cvmpc_ros.nodes.conversions import joint_state_to_arrays, to_joint_trajectory

    cfg = load_panda_config()
    names = list(cfg.joint_names)
    home = cfg.home_q("center")
    node = ros["node"]
    states: list[tuple[np.ndarray, np.ndarray, float]] = []
    markers: list[Any] = []
    node.create_subscription(JointState, "/joint_states",
                             lambda m: states.append(joint_state_to_arrays(m, names)), 100)
    node.create_subscription(MarkerArray, "/sim/markers", markers.append, 10)
    pub = node.create_publisher(JointTrajectory, "joint_command", 10)
    _spin_until(ros, lambda: len(states) > 0, 30.0, "the first /joint_states")
    _spin_until(ros, lambda: pub.get_subscription_count() > 0, 10.0, "sim_bridge's joint_command subscription")

    bad = to_joint_trajectory(home, np.zeros(7), np.zeros(7), names)
    bad.points[0].positions[0] = float("nan")
    pub.publish(bad)
    wrong = to_joint_trajectory(home + 0.1, np.zeros(7), np.zeros(7), names)
    wrong.joint_names[6] = "elbow"
    pub.publish(wrong)
    n = len(states)
    t_wall = time.monotonic()
    _spin_until(ros, lambda: len(states) >= n + 100, 5.0, "100 more states")
    rate = 100 / (time.monotonic() - t_wall)
    np.testing.assert_allclose(states[-1][0], home, atol=1e-3)  # held (controller sag ~2e-4): bad ones dropped
    dt = np.diff([s[2] for s in states[-100:]])
    assert np.all(dt > 0.0)
    assert abs(np.median(dt) - 0.002) < 1e-6, f"joint_states every {np.median(dt) * 1e3:.2f} ms of sim time"
    _spin_until(ros, lambda: len(markers) > 0, 5.0, "/sim/markers")
    shapes = sorted(m.type for m in markers[-1].markers if m.action == 0)
    assert shapes == [1, 1], f"tray and cube markers expected, got types {shapes}"

    # one feasible moving command (ddq 10 rad/s^2 for one period on joint 1), unstamped, then silence
    q, dq, ddq = home.copy(), np.zeros(7), np.zeros(7)
    ddq[0] = 10.0
    dq[0] = ddq[0] * PERIOD
    q[0] += 0.5 * ddq[0] * PERIOD**2
    pub.publish(to_joint_trajectory(q, dq, ddq, names))
    n = len(states)
    t_cmd = states[-1][2]
    _spin_until(ros, lambda: states[-1][2] > t_cmd + 0.4, 5.0, "0.4 s of states after the command")
    moved = states[-1][0][0] - home[0]
    # to 0.002 rad, 0.2 rad/s; coasting (10 rad/s^2 kept for 40 ms, to 0.6 rad/s) to the 0.1 s
    # timeout; a jerk-limited stop at 7.5 rad/s^2 (0.024 rad): ~0.066 rad
    print(f"joint_states at {rate:.0f} Hz (wall), joint 1 moved {moved:.4f} rad, final |dq| "
          f"{np.abs(states[-1][1]).max():.1e} rad/s")
    assert 0.04 < moved < 0.09
    assert np.abs(states[-1][1]).max() < 1e-2
    dqs = np.array([s[1][0] for s in states[n:]])
    ts = np.array([s[2] for s in states[n:]])
    # measured accelerations (velocity differences over >= 10 ms) within the limit
    k = 5
    acc = (dqs[k:] - dqs[:-k]) / (ts[k:] - ts[:-k])
    assert np.all(np.abs(acc) < 1.2 * cfg.limits.acceleration[0]), f"max |ddq1| {np.abs(acc).max():.1f}"
