"""The sim_bridge node over real DDS: rolling JointTrajectory messages executed as a Jazzy
joint_trajectory_controller does, JTC's rejections (with their reasons on /diagnostics and in the
log), /joint_states, ground truth, markers, ~/reset, the robot clock and a clean Ctrl-C.

The node runs as a subprocess on a private ROS_DOMAIN_ID with discovery limited to localhost;
this process talks to it through its own rclpy context in the same domain. The messages are
hand-made (:func:`cvmpc_ros.control.joint_trajectory.rolling`), stamped on the bridge's clock.
"""

from __future__ import annotations

import math
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ros_helpers import domain_id, ros_client, spin_until, start_node, stop

from cvmpc_ros.control.joint_trajectory import rolling
from cvmpc_ros.nodes.processes import interrupt, node_command
from cvmpc_ros.robot.config import load_robot_config
from sim_bridge.bridge import RESET_CLOCK_GRID, RESET_GAP, offset_after_reset, rejection_kind
from sim_bridge.jtc import JtcConfig, TrajectoryRejected, validate

REPO = Path(__file__).resolve().parents[1]
PERIOD = 0.02  # [s] control period of config/sim.yaml
CLOCK_START = 1.0  # [s] the bridge's clock at start (sim_bridge.simulator.CLOCK_START)
N_MOVE = 25  # periods of the joint-1 motion
N_HOLD = 5  # messages after its end
DELTA = 0.05  # [rad] joint-1 motion
TRACK_TOL = 0.005  # [rad] |q1 - target| after the motion and the hold
DIAG_NAME = "sim_bridge: simulated robot"


def _bridge_cmd() -> list[str]:
    return node_command("sim_bridge")


# ---------------------------------------------------------------- without DDS
def test_help_exits_zero_and_lists_topics() -> None:
    r = subprocess.run([*_bridge_cmd(), "--help"], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert r.returncode == 0, r.stderr
    for word in ("joint_command", "/joint_states", "/sim/slip", "~/reset", "sync", "tracking", "franka_pid",
                 "interpolate_from_desired_state", "allow_nonzero_velocity_at_trajectory_end", "cmd_timeout",
                 "/diagnostics", "rejected"):
        assert word in r.stdout, word
    for gone in ("command_timeout", "brake_acceleration_scale", "command_convention", "interpolation"):
        assert gone not in r.stdout, gone


def test_unknown_tracking_mode_is_one_line_and_exit_2() -> None:
    dom = domain_id()
    r = subprocess.run([*_bridge_cmd(), "--ros-args", "-p", "tracking:=ideal"], capture_output=True, text=True,
                       timeout=60, cwd=REPO, env=_env(dom))
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "tracking" in lines[0] and "franka_pid" in lines[0], r.stderr
    assert "Traceback" not in r.stderr + r.stdout


def test_parameter_out_of_range_is_one_line_and_exit_2() -> None:
    """The declared ranges hold (rclpy rejects the value): joint_state_rate is 1..1000 Hz."""
    r = subprocess.run([*_bridge_cmd(), "--ros-args", "-p", "joint_state_rate:=5000.0"], capture_output=True,
                       text=True, timeout=60, cwd=REPO, env=_env(domain_id()))
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "joint_state_rate" in lines[0], r.stderr
    assert "Traceback" not in r.stderr + r.stdout


def test_clock_start_is_the_evaluations() -> None:
    """The bridge's clock starts where the in-process evaluation's executor clock does."""
    from cvmpc_ros.evaluation import episode
    from sim_bridge import simulator

    assert simulator.CLOCK_START == episode.CLOCK_START == CLOCK_START


def test_reset_puts_the_clock_on_round_values() -> None:
    """~/reset after motion: the clock lands on the next multiple of 100 s at least RESET_GAP on,
    whatever the episode before left (so each episode starts at the same clock value); a reset
    without motion keeps it."""
    assert RESET_CLOCK_GRID == 100.0 and RESET_GAP == 0.1
    assert offset_after_reset(0.0, 0.0) == 0.0  # the bridge's own first reset, or one without motion
    first = offset_after_reset(0.0, 12.34)
    second = offset_after_reset(first, 7.02)
    assert (first, second) == (100.0, 200.0)  # exactly: the clock reads CLOCK_START + 100, + 200
    assert offset_after_reset(second, 0.0) == 200.0
    # however long the episode (as long as it is under 99.9 s), the same value
    assert {offset_after_reset(100.0, t) for t in (0.02, 3.3, 7.54, 99.88)} == {200.0}
    # never less than RESET_GAP on: a message from before the reset is still told apart
    assert offset_after_reset(0.0, 99.95) == 200.0 and offset_after_reset(0.0, 99.8) == 100.0
    for t_off, t in ((0.0, 99.85), (100.0, 99.95), (200.0, 1e-3)):
        assert offset_after_reset(t_off, t) - (t_off + t) >= RESET_GAP - 1e-12


def test_rejection_kind_ignores_numbers() -> None:
    a = "Received trajectory with non-zero start time (0.050000) that ends in the past (0.550000)"
    b = "Received trajectory with non-zero start time (12.340000) that ends in the past (12.360000)"
    assert rejection_kind(a) == rejection_kind(b)
    assert rejection_kind("Non-finite positions at point #0.") != rejection_kind("Non-finite velocities at point #0.")


# ---------------------------------------------------------------- helpers
def _env(domain: int) -> dict[str, str]:
    import os

    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def _min_jerk(k: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position fraction, velocity [1/s] and acceleration [1/s^2] of a min-jerk 0->1 over n periods
    at periods k (clamped to [0, n]: at rest outside)."""
    tt = n * PERIOD
    s = np.clip(np.asarray(k, dtype=np.float64) / n, 0.0, 1.0)
    return (10 * s**3 - 15 * s**4 + 6 * s**5,
            (30 * s**2 - 60 * s**3 + 30 * s**4) / tt,
            (60 * s - 180 * s**2 + 120 * s**3) / tt**2)


def _motion(home: np.ndarray, k: int, n: int = N_MOVE, delta: float = DELTA
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rest of a joint-1 min-jerk motion seen from period k: (q, dq, ddq) of periods k+1 .. n
    (one point at rest at the end once k >= n), as the points of a rolling trajectory."""
    ks = np.arange(k + 1, max(n, k + 1) + 1)
    s, ds, dds = _min_jerk(ks, n)
    q = np.tile(home, (ks.size, 1))
    dq = np.zeros_like(q)
    ddq = np.zeros_like(q)
    q[:, 0] += delta * s
    dq[:, 0] = delta * ds
    ddq[:, 0] = delta * dds
    return q, dq, ddq


def _rolling_msg(stamp: float, home: np.ndarray, k: int, names: list[str], n: int = N_MOVE,
                 delta: float = DELTA) -> Any:
    from cvmpc_ros.nodes.conversions import to_joint_trajectory_msg

    return to_joint_trajectory_msg(rolling(stamp, PERIOD, *_motion(home, k, n, delta)), names)


@pytest.fixture
def ros(request: pytest.FixtureRequest) -> Iterator[dict[str, Any]]:
    """A sim_bridge subprocess (``request.param``: sync, or (sync, robot profile)) and an rclpy node
    in its private domain; ``out`` is the bridge's output once it is stopped (for the tests' own
    checks)."""
    sync, robot = request.param if isinstance(request.param, tuple) else (request.param, "panda")
    dom = domain_id()  # each test its own domain
    proc = start_node([*_bridge_cmd(), "--ros-args", "-p", f"sync:={str(bool(sync)).lower()}",
                       "-p", f"robot:={robot}"], dom, REPO)
    env: dict[str, Any] = {"proc": proc, "out": None, "robot": robot}
    try:
        with ros_client(dom, "test_sim_bridge") as (node, ex):
            env |= {"node": node, "ex": ex}
            yield env
    finally:
        if env["out"] is None:
            stop(proc, "sim_bridge")


def _stop(ros: dict[str, Any]) -> str:
    ros["out"] = stop(ros["proc"], "sim_bridge")
    return str(ros["out"])


def _spin_until(ros: dict[str, Any], cond: Callable[[], bool], timeout: float, what: str) -> None:
    spin_until(ros["ex"], cond, timeout, what, {"sim_bridge": ros["proc"]})


class _Listener:
    """Joint states, /clock, ground truth and the bridge's diagnostics, as they arrive."""

    def __init__(self, node: Any, names: list[str]):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64
        from visualization_msgs.msg import MarkerArray

        from cvmpc_ros.nodes.conversions import diagnostic_values, joint_state_to_arrays, time_to_sec

        self.states: list[tuple[np.ndarray, np.ndarray, float]] = []
        self.names_seen: list[str] = []
        self.clock: list[float] = []
        self.slips: list[float] = []
        self.tray: list[str] = []
        self.obj: list[str] = []
        self.markers: list[Any] = []
        self.diags: list[dict[str, str]] = []

        def on_js(m: JointState) -> None:
            self.names_seen = list(m.name)
            self.states.append(joint_state_to_arrays(m, names))

        def on_diag(m: DiagnosticArray) -> None:
            d = diagnostic_values(m, DIAG_NAME)
            if d:
                self.diags.append(d)

        node.create_subscription(JointState, "/joint_states", on_js, 100)
        node.create_subscription(Clock, "/clock", lambda m: self.clock.append(time_to_sec(m.clock)), 100)
        node.create_subscription(Float64, "/sim/slip", lambda m: self.slips.append(m.data), 100)
        node.create_subscription(PoseStamped, "/sim/tray_pose", lambda m: self.tray.append(m.header.frame_id), 100)
        node.create_subscription(PoseStamped, "/sim/object_pose", lambda m: self.obj.append(m.header.frame_id), 100)
        node.create_subscription(MarkerArray, "/sim/markers", self.markers.append, 10)
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)

    def diag(self, key: str, default: str = "") -> str:
        return self.diags[-1].get(key, default) if self.diags else default


def _start(ros: dict[str, Any]) -> tuple[_Listener, Any, Any, list[str], np.ndarray]:
    """Subscriptions, the joint_command publisher and the ~/reset client, once the bridge runs."""
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory

    cfg = load_robot_config(ros["robot"])
    names = list(cfg.joint_names)
    node = ros["node"]
    lis = _Listener(node, names)
    pub = node.create_publisher(JointTrajectory, "joint_command", 10)
    reset = node.create_client(Trigger, "/sim_bridge/reset")
    _spin_until(ros, lambda: len(lis.states) > 0, 30.0, "the first /joint_states")
    _spin_until(ros, lambda: pub.get_subscription_count() > 0, 10.0, "sim_bridge's joint_command subscription")
    assert lis.names_seen == names
    return lis, pub, reset, names, cfg.home_q("center")


def _call_reset(ros: dict[str, Any], reset: Any) -> None:
    from std_srvs.srv import Trigger

    assert reset.wait_for_service(timeout_sec=10.0)
    fut = reset.call_async(Trigger.Request())
    _spin_until(ros, fut.done, 10.0, "the ~/reset response")
    assert fut.result().success, fut.result().message


# ---------------------------------------------------------------- sync (lockstep)
@pytest.mark.ros
@pytest.mark.parametrize("ros", [(True, "panda"), (True, "fr3")], indirect=True, ids=["panda", "fr3"])
def test_lockstep_follows_rolling_trajectories_with_ground_truth_and_reset(ros: dict[str, Any]) -> None:
    """Each rolling trajectory (the rest of a min-jerk motion of joint 1, stamped with the newest
    state's time) advances exactly one control period; the joints follow it and hold its end;
    ground truth comes once per period; ~/reset puts the robot back, the clock on to the next multiple
    of 100 s, and a message from before it is ignored. For each robot profile (robot:=fr3 publishes
    and accepts fr3_joint1..7)."""
    lis, pub, reset, names, home = _start(ros)
    q0, _, t0 = lis.states[-1]
    assert t0 == pytest.approx(CLOCK_START, abs=1e-9), "the clock starts at CLOCK_START"
    np.testing.assert_allclose(q0, home, atol=1e-9)
    n_truth = len(lis.slips)

    stamps = []
    for k in range(N_MOVE + N_HOLD):
        t_prev = lis.states[-1][2]
        pub.publish(_rolling_msg(t_prev, home, k, names))

        def newer(t_prev: float = t_prev) -> bool:
            return lis.states[-1][2] > t_prev + 1e-6

        _spin_until(ros, newer, 10.0, f"the state after message {k}")
        stamps.append(lis.states[-1][2])

    np.testing.assert_allclose(np.diff([t0, *stamps]), PERIOD, atol=1e-6)  # one period per message
    q_end, dq_end, _ = lis.states[-1]
    assert abs(q_end[0] - (home[0] + DELTA)) < TRACK_TOL, f"joint 1 at {q_end[0] - home[0]:.4f} rad of {DELTA}"
    np.testing.assert_allclose(q_end[1:], home[1:], atol=TRACK_TOL)
    assert np.abs(dq_end).max() < 0.05
    n = N_MOVE + N_HOLD
    _spin_until(ros, lambda: len(lis.slips) >= n_truth + n and len(lis.obj) >= n_truth + n, 5.0, "ground truth")
    assert set(lis.tray) == {"world"} and set(lis.obj) == {"tray"}
    print(f"joint-1 error {q_end[0] - home[0] - DELTA:+.2e} rad, others max {np.abs(q_end[1:] - home[1:]).max():.2e} "
          f"rad, max slip {max(lis.slips):.2e} m")
    assert max(lis.slips) < 1e-3, f"slip {max(lis.slips) * 1e3:.3f} mm"
    _spin_until(ros, lambda: lis.diag("received") == str(n), 5.0, f"/diagnostics received = {n}")
    assert lis.diag("rejected") == "0" and lis.diag("mode") == "sync"
    assert lis.diag("tracking") == "computed_torque"

    # ~/reset puts joint 1 back; the clock goes on to the next multiple of 100 s (exactly)
    def reset_state() -> tuple[np.ndarray, np.ndarray, float]:
        _call_reset(ros, reset)
        m = len(lis.states)
        _spin_until(ros, lambda: len(lis.states) > m, 5.0, "a state after the reset")
        return lis.states[-1]

    q_r, dq_r, t_r = reset_state()
    np.testing.assert_allclose(q_r, home, atol=1e-9)
    np.testing.assert_allclose(dq_r, 0.0, atol=1e-12)
    assert t_r == CLOCK_START + 100.0
    # a message computed before the reset (stamped on the old clock) is ignored, not rejected
    pub.publish(_rolling_msg(stamps[-1], home, N_MOVE + N_HOLD, names))
    _spin_until(ros, lambda: lis.diag("ignored_before_reset") == "1", 5.0, "/diagnostics ignored_before_reset = 1")
    assert lis.diag("rejected") == "0" and lis.states[-1][2] == t_r
    # the executor holds the new start: a message stamped after the reset moves from there
    pub.publish(_rolling_msg(t_r, home, 0, names))
    _spin_until(ros, lambda: lis.states[-1][2] > t_r + 1e-6, 10.0, "the state after the reset's first message")
    assert abs(lis.states[-1][0][0] - home[0]) < 1e-3
    # a second reset after that one period: the next round value
    assert reset_state()[2] == CLOCK_START + 200.0
    ts = [s[2] for s in lis.states]
    assert np.all(np.diff(ts) >= 0.0), "the clock ran backwards"


@pytest.mark.ros
@pytest.mark.parametrize("ros", [(True, "panda"), (True, "fr3")], indirect=True, ids=["panda", "fr3"])
def test_lockstep_rejects_what_a_jtc_rejects_with_its_reasons(ros: dict[str, Any]) -> None:
    """One message per JTC rejection (wrong and partial joint names, non-increasing
    time_from_start, a moving last point, a non-finite value, a stamped trajectory wholly in the
    past, twice: a repeated kind goes to the throttled log line, an effort field): each is rejected
    with JTC's reason (in the log, the last one and the count on /diagnostics) and the robot does not
    move; then a good one moves it."""
    from cvmpc_ros.nodes.conversions import joint_trajectory_msg_to_raw

    lis, pub, _, names, home = _start(ros)
    q0, _, t0 = lis.states[-1]

    def good() -> Any:
        return _rolling_msg(t0, home, 0, names)

    bad: list[tuple[str, Any]] = []
    m = good()
    m.joint_names[6] = "elbow"
    bad.append(("doesn't match the controller's joints", m))
    m = good()
    m.joint_names = names[:6]
    for p in m.points:
        p.positions, p.velocities, p.accelerations = p.positions[:6], p.velocities[:6], p.accelerations[:6]
    bad.append(("don't match the controller joints", m))
    m = good()
    m.points[2].time_from_start = m.points[1].time_from_start
    bad.append(("not strictly increasing", m))
    m = good()
    m.points[-1].velocities[3] = 0.01
    bad.append(("is not zero", m))
    m = good()
    m.points[5].positions[2] = math.nan
    bad.append(("Non-finite positions", m))
    m = _rolling_msg(0.05, home, 0, names)  # stamped: starts at 0.05 s, ends at 0.55 s < t0 = 1 s
    bad.append(("ends in the past", m))
    m = _rolling_msg(0.07, home, 0, names)  # the same kind again (other numbers): the throttled log line
    bad.append(("ends in the past", m))
    m = good()
    m.points[0].effort = [0.0] * 7
    bad.append(("effort", m))

    cfg = JtcConfig(joint_names=tuple(names))
    reasons = []
    for what, msg in bad:  # the reasons JTC gives (sim_bridge.jtc, checked against JTC in test_jtc)
        with pytest.raises(TrajectoryRejected) as ei:
            validate(joint_trajectory_msg_to_raw(msg), cfg, now=t0)
        assert what in ei.value.reason, (what, ei.value.reason)
        reasons.append(ei.value.reason)
    n_states = len(lis.states)
    for _, msg in bad:
        pub.publish(msg)
    nb = str(len(bad))
    _spin_until(ros, lambda: lis.diag("rejected") == nb, 10.0, f"/diagnostics rejected = {nb}")
    assert lis.diag("last_rejection") == reasons[-1]
    assert lis.diag("received") == "0"
    _spin_until(ros, lambda: len(lis.states) > n_states, 5.0, "the idle republish")  # 2 Hz, unchanged
    for q, _, t in lis.states:
        assert t == t0, "a rejected message advanced the simulation"
        np.testing.assert_array_equal(q, q0)

    # a good one (stamped with the bridge's time: one point 0.1 s later, at rest) moves joint 1
    from cvmpc_ros.nodes.conversions import to_joint_trajectory_msg

    q_goal = home.copy()
    q_goal[0] += 0.02
    one = rolling(t0, 0.1, q_goal[None], np.zeros((1, 7)), np.zeros((1, 7)))
    pub.publish(to_joint_trajectory_msg(one, names))
    _spin_until(ros, lambda: lis.states[-1][2] > t0 + 1e-6, 10.0, "the state after the good message")
    q1, _, t1 = lis.states[-1]
    assert t1 == pytest.approx(t0 + PERIOD, abs=1e-6)
    assert 5e-4 < q1[0] - home[0] < 0.02, f"joint 1 moved {q1[0] - home[0]:.2e} rad"
    _spin_until(ros, lambda: lis.diag("received") == "1", 5.0, "/diagnostics received = 1")
    assert lis.diag("rejected") == nb

    out = _stop(ros)
    for r in reasons:
        assert r in out, f"reason not logged: {r}"
    assert "Traceback" not in out


# ---------------------------------------------------------------- real time
@pytest.mark.ros
@pytest.mark.parametrize("ros", [(False, "panda"), (False, "fr3")], indirect=True, ids=["panda", "fr3"])
def test_real_time_states_markers_trajectory_hold_and_reset(ros: dict[str, Any]) -> None:
    """Real time: 500 Hz joint states on a monotonic clock from CLOCK_START, markers; a zero-stamped
    trajectory starts on arrival, is followed and its last point held (JTC); a bad message is
    rejected with its reason on /diagnostics; ~/reset goes back to the start, the clock does not."""
    import time

    lis, pub, reset, names, home = _start(ros)
    assert lis.states[0][2] >= CLOCK_START
    n = len(lis.states)
    t_wall = time.monotonic()
    _spin_until(ros, lambda: len(lis.states) >= n + 100, 5.0, "100 more states")
    rate = 100 / (time.monotonic() - t_wall)
    np.testing.assert_allclose(lis.states[-1][0], home, atol=1e-3)  # held (controller sag ~2e-4)
    dt = np.diff([s[2] for s in lis.states[-100:]])
    assert np.all(dt > 0.0)
    assert abs(np.median(dt) - 0.002) < 1e-6, f"joint_states every {np.median(dt) * 1e3:.2f} ms of sim time"
    _spin_until(ros, lambda: len(lis.markers) > 0, 5.0, "/sim/markers")
    shapes = sorted(m.type for m in lis.markers[-1].markers if m.action == 0)
    assert shapes == [1, 1], f"tray and cube markers expected, got types {shapes}"

    # a zero stamp: the trajectory starts when the JTC first samples it; 0.3 s of motion, then held
    pub.publish(_rolling_msg(0.0, home, 0, names, n=15))
    t_cmd = lis.states[-1][2]
    _spin_until(ros, lambda: lis.states[-1][2] > t_cmd + 0.6, 5.0, "0.6 s of states after the trajectory")
    q_end, dq_end, _ = lis.states[-1]
    print(f"joint_states at {rate:.0f} Hz (wall), joint 1 moved {q_end[0] - home[0]:.4f} rad, final |dq| "
          f"{np.abs(dq_end).max():.1e} rad/s")
    assert abs(q_end[0] - home[0] - DELTA) < 2e-3
    assert np.abs(dq_end).max() < 1e-2
    _spin_until(ros, lambda: lis.diag("received") == "1", 5.0, "/diagnostics received = 1")

    bad = _rolling_msg(0.0, home, 0, names)
    bad.points[0].positions[0] = math.nan
    pub.publish(bad)
    _spin_until(ros, lambda: lis.diag("rejected") == "1", 5.0, "/diagnostics rejected = 1")
    assert "Non-finite positions" in lis.diag("last_rejection")
    assert abs(lis.states[-1][0][0] - home[0] - DELTA) < 2e-3, "the rejected message moved the robot"

    _call_reset(ros, reset)  # the clock goes on to CLOCK_START + 100 s
    _spin_until(ros, lambda: lis.states[-1][2] > CLOCK_START + 100.1, 5.0, "0.1 s of states after the reset")
    assert lis.states[-1][2] < CLOCK_START + 110.0
    np.testing.assert_allclose(lis.states[-1][0], home, atol=1e-3)  # the executor holds the new start
    ts = [s[2] for s in lis.states]
    assert np.all(np.diff(ts) >= 0.0), "/joint_states ran backwards"
    assert lis.clock and np.all(np.diff(lis.clock) >= 0.0), "/clock ran backwards"
    assert lis.clock[0] >= CLOCK_START


@pytest.mark.ros
def test_sigint_ends_the_real_time_bridge_cleanly() -> None:
    """Ctrl-C while the real-time thread publishes: exit 0, no traceback, no ERROR line."""
    from sensor_msgs.msg import JointState

    dom = domain_id()
    proc = start_node(_bridge_cmd(), dom, REPO)
    try:
        with ros_client(dom, "test_sim_bridge_sigint") as (node, ex):
            got: list[Any] = []
            node.create_subscription(JointState, "/joint_states", got.append, 100)
            spin_until(ex, lambda: len(got) > 200, 30.0, "200 joint states", {"sim_bridge": proc})
    finally:
        interrupt([proc], timeout=10.0)
        out = proc.stdout.read() if proc.stdout is not None else ""
        if proc.stdout is not None:
            proc.stdout.close()
    print(out)
    assert proc.returncode == 0, out
    assert "Traceback" not in out and "ERROR" not in out, out
