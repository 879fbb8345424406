"""The recorder's ROS-free core on a fake clock (topic lists, bag lifecycle, events), bags read
back with rosbags; ``cvmpc label --reaction-delay`` on an operator bag; ``cvmpc mark-slip``
against a real Trigger service over DDS."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cvmpc_ros.bags import messages as M
from cvmpc_ros.bags.format import EVENT_SLIP, EVENT_START, EVENT_STOP, EVENT_TOPIC, TOPICS
from cvmpc_ros.bags.recording import EpisodeRecorder, RecorderConfig, episode_metadata, recorded_topics
from cvmpc_ros.bags.typestore import serialize
from cvmpc_ros.bags.writer import BagWriter
from cvmpc_ros.cli.main import main as cvmpc
from cvmpc_ros.errors import ConfigError, InputError
from cvmpc_ros.learning.dataset import TransitionDataset

REPO = Path(__file__).resolve().parents[1]


def test_operator_source_drops_the_simulator_topics() -> None:
    every = [t for t in TOPICS if t != EVENT_TOPIC]
    sim, dropped = recorded_topics([*every, EVENT_TOPIC], "sim")
    assert [t for t, _ in sim] == every and dropped == []  # the own events are never subscribed
    op, dropped = recorded_topics([*every, "sim/extra:std_msgs/Float64"], "operator")
    assert dropped == ["/sim/tray_pose", "/sim/object_pose", "/sim/slip", "sim/extra"]
    assert [t for t, _ in op] == ["/joint_states", "/joint_command", "/goal_pose", "/tray/pose", "/tray/twist",
                                  "/tray/accel"]
    assert dict(op)["/tray/twist"] == "geometry_msgs/msg/TwistStamped"
    with pytest.raises(ConfigError, match="source must be one of sim, operator"):
        recorded_topics(every, "real")
    with pytest.raises(InputError, match="listed twice"):
        recorded_topics(["/joint_states", "/joint_states"], "sim")
    assert episode_metadata({"object": "cube", "seed": 7, "goal": [0.1, 0.2], "start": ""}) == {
        "object": "cube", "seed": "7", "goal": "0.1,0.2", "source": "recorder"}
    with pytest.raises(ConfigError, match="flush_period"):
        RecorderConfig(flush_period=0.0)


def test_episode_recorder_on_a_fake_clock(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    clock = {"ns": 5_000_000_000}
    rec = EpisodeRecorder(RecorderConfig(output_dir=tmp_path, prefix="ep", flush_period=60.0),
                          lambda: clock["ns"], wall_time=lambda: 0.0)
    js = serialize(M.joint_state(0, ["a"], np.zeros(1), np.zeros(1)), TOPICS["/joint_states"])
    rec.write("/joint_states", TOPICS["/joint_states"], js)  # no episode open: dropped
    assert rec.n_dropped == 1 and not rec.tick()
    (tmp_path / Path(str(rec.cfg.prefix) + "_19700101-000000_0000.mcap").name).write_bytes(b"")  # taken
    path = rec.start({"source": "operator"})
    assert path.name.endswith("_0001.mcap") and rec.counter == 2  # never overwritten: the next number
    for _ in range(3):
        clock["ns"] += 20_000_000
        rec.write("/joint_states", TOPICS["/joint_states"], js)
    assert rec.tick() and not rec.tick()  # flushed once; nothing new the second time
    clock["ns"] += 1
    slip_ns = rec.mark_slip()
    assert slip_ns == clock["ns"] == rec.last_event_ns
    clock["ns"] += 20_000_000
    assert rec.stop() == (path, 6) and not rec.open
    with AnyReader([path]) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        conn = [c for c in r.connections if c.topic == EVENT_TOPIC]
        ev = [(t, r.deserialize(raw, c.msgtype)) for c, t, raw in r.messages(connections=conn)]
    assert counts == {"/joint_states": 3, EVENT_TOPIC: 3}
    assert [e.frame_id for _, e in ev] == [EVENT_START, EVENT_SLIP, EVENT_STOP]
    stamps = [e.stamp.sec * 1_000_000_000 + e.stamp.nanosec for _, e in ev]
    assert stamps == [t for t, _ in ev] == [5_000_000_000, slip_ns, slip_ns + 20_000_000]


def _operator_bag(path: Path, n: int, mark_at_s: float) -> None:
    """n tray states 20 ms apart from t = 100 s (accel x = the index), one slip event at ``mark_at_s``."""
    with BagWriter(path) as w:
        for k in range(n):
            t = 100_000_000_000 + k * 20_000_000
            w.write_msg("/tray/pose", TOPICS["/tray/pose"],
                        M.pose_stamped(t, "world", np.array([0.4, 0.0, 0.5]), np.array([1.0, 0, 0, 0])), t)
            w.write_msg("/tray/twist", TOPICS["/tray/twist"], M.twist_stamped(t, "world", np.zeros(3), np.zeros(3)), t)
            w.write_msg("/tray/accel", TOPICS["/tray/accel"],
                        M.accel_stamped(t, "world", np.array([k, 0, 0]), np.zeros(3)), t)
        t = round(mark_at_s * 1e9)
        w.write_msg(EVENT_TOPIC, TOPICS[EVENT_TOPIC], M.header(t, EVENT_SLIP), t)


def test_label_reaction_delay(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "op.mcap"
    _operator_bag(bag, 60, mark_at_s=100.0 + 0.02 * 40)  # pressed at state 40
    for delay, last in ((0.0, 40), (0.3, 25), (0.31, 25), (5.0, 1)):
        out = tmp_path / f"d{delay}.npz"
        assert cvmpc(["label", str(bag), "-o", str(out), "--source", "operator", "--reaction-delay", str(delay)]) == 0
        ds = TransitionDataset.load(out)
        # the slip transition ends in the first state at or after press - delay (accel x = its index)
        assert ds.x_next[-1][18] == last and ds.c[-1] == 1.0 and ds.done[-1], (delay, ds.x_next[-1][18])
        assert ds.metadata["reaction_delay"] == delay
    assert "marks moved back 0.3 s" in capsys.readouterr().out
    for bad, why in ((["--reaction-delay", "-0.1", "--source", "operator"], ">= 0"),
                     (["--reaction-delay", "nan", "--source", "operator"], ">= 0"),
                     (["--reaction-delay", "0.3"], "--source operator only")):
        assert cvmpc(["label", str(bag), "-o", str(tmp_path / "bad.npz"), *bad]) == 2
        assert why in capsys.readouterr().err and not (tmp_path / "bad.npz").exists()


@pytest.mark.ros
def test_mark_slip_cli_calls_the_service(tmp_path: Path) -> None:
    from ros_helpers import domain_id, ros_client
    from std_srvs.srv import Trigger

    dom = domain_id()
    calls: list[tuple[str, float]] = []
    env = {"ROS_DOMAIN_ID": str(dom), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONUNBUFFERED": "1"}
    cmd = [sys.executable, "-m", "cvmpc_ros.cli.main", "mark-slip"]
    with ros_client(dom, "demonstrator") as (node, ex):
        def serve(name: str, ok: bool) -> Any:
            def cb(req: Any, res: Any) -> Any:
                calls.append((name, time.monotonic()))
                res.success, res.message = ok, f"{name} #{len(calls)}"
                return res
            return cb

        node.create_service(Trigger, "/demonstrator/mark_slip", serve("slip", True))
        node.create_service(Trigger, "/demonstrator/object_placed", serve("placed", False))

        def run(args: list[str], stdin: str = "") -> subprocess.CompletedProcess[str]:
            p = subprocess.Popen([*cmd, *args], env={**os.environ, **env}, stdin=subprocess.PIPE,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
            p.stdin.write(stdin)  # type: ignore[union-attr]
            p.stdin.close()  # type: ignore[union-attr]
            t_end = time.monotonic() + 60.0
            while p.poll() is None and time.monotonic() < t_end:
                ex.spin_once(timeout_sec=0.01)  # serve the calls meanwhile
            assert p.returncode is not None, "cvmpc mark-slip did not exit"
            return subprocess.CompletedProcess(p.args, p.returncode, p.stdout.read(), p.stderr.read())  # type: ignore[union-attr]

        r = run(["--once"])
        assert r.returncode == 0 and "ok: slip #1" in r.stdout, (r.stdout, r.stderr)
        r = run(["--placed"])  # refused by the (fake) demonstrator: exit 1
        assert r.returncode == 1 and "refused: placed #2" in r.stdout, (r.stdout, r.stderr)
        r = run([], stdin="\np\n\nq\n\n")  # Enter, p, Enter, q (the last Enter is never read)
        assert r.returncode == 0, r.stderr
        assert [c[0] for c in calls[2:]] == ["slip", "placed", "slip"], calls
        assert "Enter: the object slipped" in r.stdout and "slip: ok: slip #5" in r.stdout
    env["ROS_DOMAIN_ID"] = str(domain_id())  # a domain without a demonstrator
    r = subprocess.run([*cmd, "--once", "--timeout", "0.5"], env={**os.environ, **env},
                       capture_output=True, text=True, timeout=60, cwd=REPO)
    assert r.returncode == 2 and "/demonstrator/mark_slip" in r.stderr and "source:=operator" in r.stderr
