"""The recorder node over real DDS: episodes, slip events, crash safety; --help of the nodes.

The recorder runs as a subprocess on a private ROS_DOMAIN_ID with discovery limited to
localhost; this process publishes known messages through its own rclpy context in that domain
and reads the bags back with rosbags (an independent MCAP reader) and with our reader.
"""

from __future__ import annotations

import ast
import hashlib
import re
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from ros_helpers import domain_id, ros_client, spin_until, start_node, stop

from cvmpc_ros.bags.format import EVENT_SLIP, EVENT_START, EVENT_STOP, EVENT_TOPIC, TOPICS
from cvmpc_ros.nodes.processes import node_command

REPO = Path(__file__).resolve().parents[1]
N_JS = 50  # /joint_states messages of an episode (50 Hz)
PERIOD = 0.02


@pytest.mark.parametrize("name", ["recorder", "replay", "demonstrator"])
def test_help_exits_zero(name: str) -> None:
    r = subprocess.run([*node_command(name), "--help"], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert r.returncode == 0, r.stderr
    assert "usage:" in r.stdout
    words = {"recorder": ("~/start_episode", "~/mark_slip", "output_dir", "flush_period", "/joint_states",
                          "source:=operator"),
             "replay": ("--rate", "--topics", "--loop"),
             "demonstrator": ("episodes", "goal_tolerance", "/recorder/start_episode", "mpc-friction", "source",
                              "~/object_placed", "~/mark_slip", "home_position", "/joint_states", "robot")}[name]
    for w in words:
        assert w in r.stdout, w


class Graph:
    """A node subprocess and a test node in its private domain."""

    def __init__(self, proc: subprocess.Popen[str], node: Any, ex: Any) -> None:
        self.proc, self.node, self.ex = proc, node, ex

    def spin_until(self, cond: Callable[[], bool], timeout: float, what: str, alive: bool = True) -> None:
        spin_until(self.ex, cond, timeout, what, {"the node": self.proc} if alive else None, period=0.01)

    def spin_for(self, seconds: float) -> None:
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            self.ex.spin_once(timeout_sec=0.01)

    def call(self, client: Any, timeout: float = 30.0, attempt: float = 5.0) -> Any:
        """A Trigger call; retried when the response is lost (a server that has not discovered the
        client's response reader yet drops it: 'failed to send response (timeout)')."""
        from std_srvs.srv import Trigger

        t_end = time.monotonic() + timeout
        while True:
            fut = client.call_async(Trigger.Request())
            try:
                self.spin_until(fut.done, min(attempt, t_end - time.monotonic()), f"the response of {client.srv_name}")
                return fut.result()
            except AssertionError:
                client.remove_pending_request(fut)
                if time.monotonic() >= t_end or self.proc.poll() is not None:
                    raise
                print(f"no response from {client.srv_name} within {attempt:g} s: calling again")


@pytest.fixture
def recorder(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Graph]:
    """A recorder subprocess (extra ``-p`` arguments: ``request.param``) writing into tmp_path/bags."""
    extra: list[str] = list(getattr(request, "param", []))
    dom = domain_id()
    args = ["-p", f"output_dir:={tmp_path / 'bags'}", "-p", "flush_period:=0.5"]
    for e in extra:
        args += ["-p", e]
    proc = start_node([*node_command("recorder"), "--ros-args", *args], dom, tmp_path)
    try:
        with ros_client(dom, "test_recorder") as (node, ex):
            yield Graph(proc, node, ex)
    finally:
        stop(proc, "recorder")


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
        def matched(p: str = p) -> bool:
            return bool(h[p].get_subscription_count() > 0)

        g.spin_until(matched, 10.0, f"the recorder's subscription ({p})")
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
    m = re.fullmatch(r"episode_\d{8}-\d{6}_(\d{4})\.mcap", bag.name)
    assert m, bag.name  # _0000 unless a lost response made the test call again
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
    assert r.success and r.message.endswith(f"_{int(m.group(1)) + 1:04d}.mcap"), r.message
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


# ---------------------------------------------------------------- demonstrator
def test_episode_monitor_outcomes() -> None:
    import numpy as np

    from cvmpc_ros.demos.monitor import HALTED, REACHED, REJECTED, SLIP, TIMEOUT, EpisodeMonitor

    q = np.array([1.0, 0.0, 0.0, 0.0])
    goal = np.array([0.5, 0.0, 0.4])
    m = EpisodeMonitor(goal, time_limit=2.0, settle_steps=5)
    for k in range(4):  # moving fast near the goal: not at rest
        m.on_tray(10.0 + PERIOD * k, goal + np.array([0.01 * (k % 2), 0, 0]), q)
    assert not m.outcome
    for k in range(4, 10):
        m.on_tray(10.0 + PERIOD * k, goal + np.array([0.005, 0, 0]), q)
        m.on_tray(10.0 + PERIOD * k, goal + np.array([0.005, 0, 0]), q)  # republished stamps count once
    assert m.outcome == REACHED and m.time_s == pytest.approx(PERIOD * 5)  # at rest from k = 5
    m = EpisodeMonitor(goal, time_limit=1.0)
    m.on_slip(0.05)  # a stale reading from before the reset is ignored
    m.on_slip(0.0)
    m.on_slip(0.021)
    assert m.outcome == SLIP and m.slip_max == 0.021
    m = EpisodeMonitor(goal, time_limit=1.0)
    for k in range(60):
        m.on_tray(PERIOD * k, goal + np.array([0.1, 0, 0]), q)
    assert m.outcome == TIMEOUT and m.elapsed == pytest.approx(1.0, abs=PERIOD)
    m = EpisodeMonitor(goal)
    m.on_controller("halted-limit", "from the last episode")  # before 'moving': not this goal's
    m.on_controller("moving", "driving to the goal")
    assert not m.outcome
    m.on_controller("halted-limit", "safety filter: position")
    assert m.outcome == HALTED and "position" in m.reason
    m = EpisodeMonitor(goal)
    m.on_controller("rejected-goal", "outside the workspace")
    assert m.outcome == REJECTED


@pytest.mark.ros
def test_demonstrator_sequences_episodes(recorder: Graph, tmp_path: Path) -> None:
    """The demonstrator against the recorder and a fake bridge (which drives the tray to the goal
    itself in episode 1 and lets the object slip in episode 2): two bags with their goals,
    metadata and events, one line per episode, exit 0."""
    import numpy as np
    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger

    from cvmpc_ros.bags.reader import read_bag
    from cvmpc_ros.evaluation.runner import EvalConfig, episode_goals

    g = recorder
    n = g.node
    st: dict[str, Any] = {"ep": 0, "t": 50.0, "p": np.array([0.45, 0.0, 0.45]), "slip": 0.0, "goal": None}
    pub_tray = n.create_publisher(PoseStamped, "/sim/tray_pose", 10)
    pub_slip = n.create_publisher(Float64, "/sim/slip", 10)

    def publish() -> None:
        m = PoseStamped()
        m.header.frame_id = "world"
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(round(st["t"] * 1e9), 1_000_000_000)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in st["p"])
        m.pose.orientation.w = 1.0
        pub_tray.publish(m)
        pub_slip.publish(Float64(data=st["slip"]))

    def on_reset(req: Any, res: Any) -> Any:
        st.update(ep=st["ep"] + 1, p=np.array([0.45, 0.0, 0.45]), slip=0.0, goal=None)
        publish()
        res.success, res.message = True, "reset"
        return res

    def on_goal(m: PoseStamped) -> None:
        st["goal"] = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])

    def tick() -> None:
        st["t"] += PERIOD
        if st["goal"] is not None:
            if st["ep"] == 1:
                st["p"] = st["p"] + 0.2 * (st["goal"] - st["p"])
            else:
                st["slip"] += 0.002
        publish()

    n.create_service(Trigger, "/sim_bridge/reset", on_reset)
    n.create_subscription(PoseStamped, "/goal_pose", on_goal, 10)
    t_wait = time.monotonic()
    g.spin_until(lambda: pub_tray.get_subscription_count() > 0 and pub_slip.get_subscription_count() > 0, 30.0,
                 "the recorder's /sim subscriptions")
    print(f"recorder matched after {time.monotonic() - t_wait:.2f} s")
    n.create_timer(PERIOD, tick)
    demo = start_node([*node_command("demonstrator"), "--ros-args", "-p", "episodes:=2", "-p", "seed:=3",
                       "-p", "time_limit:=3.0", "-p", "controller_enable:=''", "-p", "service_timeout:=30.0"],
                      g.node.context.get_domain_id(), tmp_path)
    try:
        g.spin_until(lambda: demo.poll() is not None, 50.0, "the demonstrator to finish")
    finally:
        out = stop(demo, "demonstrator")
    assert demo.returncode == 0, out
    assert re.search(r"episode 1/2: reached after \d", out) and re.search(r"episode 2/2: slip .*slip marked", out)

    goals = episode_goals(EvalConfig(controller="mpc-friction", object="cube", episodes=2, seed=3))
    bags = sorted((tmp_path / "bags").glob("episode_*.mcap"))
    assert [b.name[-9:] for b in bags] == ["0000.mcap", "0001.mcap"]
    for i, (bag, goal) in enumerate(zip(bags, goals, strict=True)):
        c = read_bag(bag)
        assert c.complete
        meta = c.metadata["cvmpc_episode"]
        assert meta["source"] == "sim" and meta["seed"] == "3" and meta["controller"] == "mpc-friction", meta
        np.testing.assert_allclose(ast.literal_eval(meta["goal"]), goal)
        gp = [m.decode().pose.position for m in c.topic("/goal_pose")]
        assert len(gp) == 1
        np.testing.assert_allclose([gp[0].x, gp[0].y, gp[0].z], goal)
        kinds = [m.decode().frame_id for m in c.topic(EVENT_TOPIC)]
        assert kinds == ([EVENT_START, EVENT_STOP] if i == 0 else [EVENT_START, EVENT_SLIP, EVENT_STOP]), kinds
        assert len(c.topic("/sim/tray_pose")) > 5
