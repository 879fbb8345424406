"""The recorder node over real DDS: episodes, slip events, crash safety; --help of the nodes.

The recorder runs as a subprocess on a private ROS_DOMAIN_ID with discovery limited to
localhost; this process publishes known messages through its own rclpy context in that domain
and reads the bags back with rosbags (an independent MCAP reader) and with our reader.
"""

from __future__ import annotations

import hashlib
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from cvmpc_ros.bags.format import EVENT_SLIP, EVENT_START, EVENT_STOP, EVENT_TOPIC, TOPICS

REPO = Path(__file__).resolve().parents[1]
N_JS = 50  # /joint_states messages of an episode (50 Hz)
PERIOD = 0.02


def _domain_id(k: int) -> int:
    return 1 + (os.getpid() * 11 + 37 * k + 5) % 230


def _node_cmd(name: str) -> list[str]:
    script = Path(sys.executable).parent / name
    return [str(script)] if script.exists() else [sys.executable, "-m", f"cvmpc_ros.nodes.{name}_node"]


@pytest.mark.parametrize("name", ["recorder", "replay", "demonstrator"])
def test_help_exits_zero(name: str) -> None:
    r = subprocess.run([*_node_cmd(name), "--help"], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert r.returncode == 0, r.stderr
    assert "usage:" in r.stdout
    words = {"recorder": ("~/start_episode", "~/mark_slip", "output_dir", "flush_period", "/joint_states"),
             "replay": ("--rate", "--topics", "--loop"),
             "demonstrator": ("episodes", "goal_tolerance", "/recorder/start_episode", "mpc-friction")}[name]
    for w in words:
        assert w in r.stdout, w


class Graph:
    """A node subprocess and a test node in its private domain."""

    def __init__(self, proc: subprocess.Popen[str], node: Any, ex: Any) -> None:
        self.proc, self.node, self.ex = proc, node, ex

    def spin_until(self, cond: Callable[[], bool], timeout: float, what: str, alive: bool = True) -> None:
        t_end = time.monotonic() + timeout
        while not cond():
            if alive:
                assert self.proc.poll() is None, f"the node exited with {self.proc.returncode}"
            assert time.monotonic() < t_end, f"timed out after {timeout} s waiting for {what}"
            self.ex.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds: float) -> None:
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            self.ex.spin_once(timeout_sec=0.01)

    def call(self, client: Any, timeout: float = 10.0) -> Any:
        from std_srvs.srv import Trigger

        fut = client.call_async(Trigger.Request())
        self.spin_until(fut.done, timeout, f"the response of {client.srv_name}")
        return fut.result()


@pytest.fixture
def recorder(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Graph]:
    """A recorder subprocess (extra ``-p`` arguments: ``request.param``) writing into tmp_path/bags."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    extra: list[str] = list(getattr(request, "param", []))
    dom = _domain_id(len(request.node.name))
    env = dict(os.environ, ROS_DOMAIN_ID=str(dom), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    args = ["-p", f"output_dir:={tmp_path / 'bags'}", "-p", "flush_period:=0.5"]
    for e in extra:
        args += ["-p", e]
    proc = subprocess.Popen([*_node_cmd("recorder"), "--ros-args", *args], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    old = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ctx = rclpy.Context()
    try:
        rclpy.init(context=ctx, domain_id=dom)
        node = rclpy.create_node("test_recorder", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        yield Graph(proc, node, ex)
    finally:
        if old is None:
            os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        else:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = old
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        if proc.stdout is not None:
            out = proc.stdout.read()
            if out:
                print("recorder output:\n" + out)
            proc.stdout.close()
        rclpy.try_shutdown(context=ctx)


def _joint_state(t: float) -> Any:
    from sensor_msgs.msg import JointState

    m = JointState(name=[f"panda_joint{i}" for i in range(1, 8)], position=[t] * 7, velocity=[0.0] * 7)
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(round(t * 1e9), 1_000_000_000)
    m.header.frame_id = "world"
    return m


def _stamp_s(stamp: Any) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _setup(g: Graph) -> dict[str, Any]:
    """Publishers, service clients and an events subscription; waits until all are matched."""
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Header
    from std_srvs.srv import Trigger

    n = g.node
    h: dict[str, Any] = {
        "js": n.create_publisher(JointState, "/joint_states", 10),
        "slip": n.create_publisher(Float64, "/sim/slip", 10),
        "goal": n.create_publisher(PoseStamped, "/goal_pose", 10),
        "start": n.create_client(Trigger, "/recorder/start_episode"),
        "stop": n.create_client(Trigger, "/recorder/stop_episode"),
        "mark": n.create_client(Trigger, "/recorder/mark_slip"),
        "events": [],
    }
    n.create_subscription(Header, EVENT_TOPIC, h["events"].append, 10)
    for c in ("start", "stop", "mark"):
        g.spin_until(h[c].service_is_ready, 30.0, f"the recorder's {c} service")
    for p in ("js", "slip", "goal"):
        g.spin_until(lambda p=p: h[p].get_subscription_count() > 0, 10.0, f"the recorder's subscription ({p})")
    return h


@pytest.mark.ros
@pytest.mark.parametrize("recorder", [["metadata.object:=cube", "metadata.seed:=7"]], indirect=True)
def test_episode_topics_counts_and_slip_events(recorder: Graph, tmp_path: Path) -> None:
    from geometry_msgs.msg import PoseStamped
    from rosbags.highlevel import AnyReader
    from std_msgs.msg import Float64

    from cvmpc_ros.bags.reader import read_bag

    g = recorder
    h = _setup(g)
    r = g.call(h["mark"])
    assert not r.success and "no episode" in r.message  # nothing open yet
    h["js"].publish(_joint_state(1.0))  # outside an episode: dropped
    g.spin_for(0.5)

    r = g.call(h["start"])
    assert r.success, r.message
    bag = Path(r.message)
    assert bag.parent == tmp_path / "bags"
    assert re.fullmatch(r"episode_\d{8}-\d{6}_0000\.mcap", bag.name), bag.name
    goal = PoseStamped()
    goal.header.frame_id = "world"
    goal.pose.position.x = 0.5
    h["goal"].publish(goal)
    stamps = [100.0 + PERIOD * k for k in range(N_JS)]
    marks: list[int] = []
    t_next = time.monotonic()
    for k, t in enumerate(stamps):
        h["js"].publish(_joint_state(t))
        h["slip"].publish(Float64(data=1e-4 * k))
        if k in (10, 35):
            marks.append(time.time_ns())
            assert g.call(h["mark"]).success
        t_next += PERIOD
        g.spin_for(max(0.0, t_next - time.monotonic()))
    g.spin_for(0.3)  # let the last messages arrive
    r = g.call(h["stop"])
    assert r.success and str(bag) in r.message, r.message
    assert not g.call(h["mark"]).success  # closed again
    g.spin_until(lambda: len(h["events"]) >= 4, 5.0, "the events on /recorder/events")
    assert [e.frame_id for e in h["events"]] == [EVENT_START, EVENT_SLIP, EVENT_SLIP, EVENT_STOP]

    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        assert counts == {"/joint_states": N_JS, "/sim/slip": N_JS, "/goal_pose": 1, EVENT_TOPIC: 4}, counts
        assert all(types[t] == TOPICS[t] for t in types), types
        got: dict[str, list[Any]] = {t: [] for t in counts}
        log_ns: dict[str, list[int]] = {t: [] for t in counts}
        for conn, ts, raw in reader.messages():
            got[conn.topic].append(reader.deserialize(raw, conn.msgtype))
            log_ns[conn.topic].append(ts)
    assert [_stamp_s(m.header.stamp) for m in got["/joint_states"]] == pytest.approx(stamps, abs=1e-9)
    assert [m.data for m in got["/sim/slip"]] == pytest.approx([1e-4 * k for k in range(N_JS)])
    assert got["/goal_pose"][0].pose.position.x == 0.5
    ev = got[EVENT_TOPIC]
    assert [e.frame_id for e in ev] == [EVENT_START, EVENT_SLIP, EVENT_SLIP, EVENT_STOP]
    slip_ns = [e.stamp.sec * 1_000_000_000 + e.stamp.nanosec for e in ev if e.frame_id == EVENT_SLIP]
    errs = [(s - m) * 1e-9 for s, m in zip(slip_ns, marks, strict=True)]
    print(f"slip event stamp - call time: {[f'{e * 1e3:.1f} ms' for e in errs]}")
    assert all(0.0 <= e < 0.05 for e in errs), errs
    assert slip_ns == [ts for e, ts in zip(ev, log_ns[EVENT_TOPIC], strict=True) if e.frame_id == EVENT_SLIP]
    # receive times: 50 Hz, in order, between the start and the stop events
    js_t = log_ns["/joint_states"]
    assert js_t == sorted(js_t) and log_ns[EVENT_TOPIC][0] <= js_t[0] and js_t[-1] <= log_ns[EVENT_TOPIC][-1]
    assert (js_t[-1] - js_t[0]) * 1e-9 == pytest.approx((N_JS - 1) * PERIOD, abs=0.25)
    meta = read_bag(bag).metadata["cvmpc_episode"]
    assert meta == {"object": "cube", "seed": "7", "source": "recorder"}, meta

    # the next episode is a new file with the next counter
    r = g.call(h["start"])
    assert r.success and r.message.endswith("_0001.mcap"), r.message
    assert g.call(h["stop"]).success


@pytest.mark.ros
def test_kill_9_loses_at_most_the_flush_period(recorder: Graph, tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    from cvmpc_ros.bags.reader import read_bag
    from cvmpc_ros.bags.writer import BagError
    from cvmpc_ros.cli.main import main as cvmpc

    g = recorder
    h = _setup(g)
    r = g.call(h["start"])
    assert r.success, r.message
    bag = Path(r.message)
    sent: list[float] = []
    t_next = time.monotonic()
    t_end = t_next + 2.5
    k = 0
    while time.monotonic() < t_end:
        t = 100.0 + PERIOD * k
        h["js"].publish(_joint_state(t))
        sent.append(t)
        k += 1
        t_next += PERIOD
        g.spin_for(max(0.0, t_next - time.monotonic()))
    kill_ns = time.time_ns()
    g.proc.send_signal(signal.SIGKILL)
    g.proc.wait(timeout=5)

    c = read_bag(bag, salvage=True)
    assert not c.complete
    js = c.topic("/joint_states")
    assert js, "nothing salvaged"
    got = [_stamp_s(m.decode().header.stamp) for m in js]
    assert got == pytest.approx(sent[: len(got)], abs=1e-9)  # a prefix of what was sent, in order
    lost_s = (kill_ns - js[-1].log_time_ns) * 1e-9
    print(f"kill -9 after {len(sent)} messages ({len(sent) * PERIOD:.2f} s): {len(js)} salvaged, "
          f"last log time {lost_s:.3f} s before the kill (flush_period 0.5 s)")
    assert 0.0 <= lost_s <= 1.0, lost_s
    with pytest.raises(BagError, match=re.escape(bag.name)):
        read_bag(bag)

    digest = hashlib.sha256(bag.read_bytes()).hexdigest()
    dst = tmp_path / "recovered.mcap"
    assert cvmpc(["bag", "recover", str(bag), "-o", str(dst)]) == 0
    assert hashlib.sha256(bag.read_bytes()).hexdigest() == digest  # the original is untouched
    assert read_bag(dst).complete
    with AnyReader([dst]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/joint_states"] == len(js) and counts[EVENT_TOPIC] == 1  # the start event
