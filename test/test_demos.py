"""collect -> bags -> label: real demonstrator episodes, bags read back independently, labels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cvmpc_ros.bags import messages as M
from cvmpc_ros.bags.format import EVENT_SLIP, EVENT_TOPIC, TOPICS, TRAY_TOPICS
from cvmpc_ros.bags.writer import BagError, BagWriter
from cvmpc_ros.cli.main import main as cvmpc
from cvmpc_ros.learning.dataset import TransitionDataset


def _synthetic_bag(path: Path, n: int, slip_at: int | None, mark_at: int | None = None,
                   with_tray: bool = True, flush_period: float = 0.5) -> None:
    """n states 20 ms apart moving along x; /sim/slip crosses 2 cm at state ``slip_at``."""
    with BagWriter(path, flush_period=flush_period) as w:
        for k in range(n):
            t = k * 20_000_000
            p = np.array([0.4 + 0.001 * k, 0.0, 0.5])
            if with_tray:
                ps = M.pose_stamped(t, "world", p, np.array([1.0, 0, 0, 0]))
                w.write_msg("/tray/pose", TOPICS["/tray/pose"], ps, t)
                tw = M.twist_stamped(t, "world", np.array([0.05, 0, 0]), np.zeros(3))
                w.write_msg("/tray/twist", TOPICS["/tray/twist"], tw, t)
                ac = M.accel_stamped(t, "world", np.array([k, 0, 0]), np.zeros(3))
                w.write_msg("/tray/accel", TOPICS["/tray/accel"], ac, t)
            slip = 0.03 if slip_at is not None and k >= slip_at else 0.001 * (k % 3)
            w.write_msg("/sim/slip", TOPICS["/sim/slip"], M.float64(slip), t)
            if mark_at is not None and k == mark_at:
                w.write_msg(EVENT_TOPIC, TOPICS[EVENT_TOPIC], M.header(t, EVENT_SLIP), t)


def test_label_marks_the_crossing_transition(tmp_path: Path) -> None:
    d = tmp_path / "bags"
    _synthetic_bag(d / "a.mcap", 30, slip_at=12)
    _synthetic_bag(d / "b.mcap", 20, slip_at=None, mark_at=7)
    out = tmp_path / "ds.npz"
    assert cvmpc(["label", str(d), "-o", str(out), "--c-friction", "2.5"]) == 0
    ds = TransitionDataset.load(out)
    a = ds.episode == 0
    assert int(a.sum()) == 12, "episode a must end with the transition into the first slipped state (11 -> 12)"
    assert ds.c[a][-1] == 2.5 and ds.done[a][-1] and not ds.c[a][:-1].any()
    # state 11 -> 12: accel x encodes the index
    assert ds.x[a][-1][18] == 11 and ds.x_next[a][-1][18] == 12
    b = ds.episode == 1
    assert int(b.sum()) == 19 and not ds.c[b].any() and ds.done[b][-1] and ds.n_slips == 1
    # operator labels: episode b's mark at state 7, episode a has no mark
    out2 = tmp_path / "op.npz"
    assert cvmpc(["label", str(d), "-o", str(out2), "--source", "operator"]) == 0
    op = TransitionDataset.load(out2)
    assert int((op.episode == 1).sum()) == 7 and op.c[op.episode == 1][-1] == 1.0
    assert int((op.episode == 0).sum()) == 29 and not op.c[op.episode == 0].any()


def test_label_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _synthetic_bag(tmp_path / "notray.mcap", 10, None, with_tray=False)
    out = tmp_path / "ds.npz"
    assert cvmpc(["label", str(tmp_path / "notray.mcap"), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "notray.mcap" in err and "/tray/pose" in err and not out.exists()
    # truncated bag: a clear error naming the file; --salvage keeps its complete messages
    _synthetic_bag(tmp_path / "full.mcap", 100, None, flush_period=0.0)  # one chunk per message
    data = (tmp_path / "full.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: int(len(data) * 0.5)])
    assert cvmpc(["label", str(tmp_path / "cut.mcap"), "-o", str(out)]) == 2
    assert "cut.mcap" in capsys.readouterr().err and not out.exists()
    assert cvmpc(["label", str(tmp_path / "cut.mcap"), "-o", str(out), "--salvage"]) == 0
    assert 0 < len(TransitionDataset.load(out)) < 99
    # never overwritten without --force
    before = out.read_bytes()
    assert cvmpc(["label", str(tmp_path / "full.mcap"), "-o", str(out)]) == 2
    assert out.read_bytes() == before
    with pytest.raises(BagError, match="exists already"):
        BagWriter(tmp_path / "full.mcap")


def test_collect_writes_bags_rosbags_reads_them(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    from rosbags.highlevel import AnyReader

    d = tmp_path / "demos"
    assert cvmpc(["collect", str(d), "--episodes", "1", "--workers", "1", "--seed", "2"]) == 0
    bags = sorted(d.glob("*.mcap"))
    assert len(bags) == 1
    with AnyReader([bags[0]]) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        types = {c.topic: c.msgtype for c in r.connections}
        n = counts["/joint_command"]
        assert n > 50 and all(counts[t] == n for t in (*TRAY_TOPICS, "/joint_states", "/sim/slip"))
        assert all(types[t] == TOPICS[t] for t in types)
        conn = next(c for c in r.connections if c.topic == "/tray/pose")
        zs = [r.deserialize(raw, conn.msgtype).pose.position.z for _, _, raw in r.messages(connections=[conn])]
        assert 0.2 < min(zs) and max(zs) < 0.7
    out = tmp_path / "ds.npz"
    assert cvmpc(["label", str(d), "-o", str(out)]) == 0
    ds = TransitionDataset.load(out)
    assert len(ds) == n - 1 and ds.n_episodes == 1


def test_collect_is_reproducible(tmp_path: Path) -> None:
    """Same seed, same demonstrations: the shipped model's recipe can be rerun bit for bit."""
    pytest.importorskip("mujoco")
    from cvmpc_ros.bags.episodes import tray_states
    from cvmpc_ros.bags.reader import read_bag

    runs = []
    for name in ("a", "b"):
        d = tmp_path / name
        args = ["collect", str(d), "--episodes", "1", "--workers", "1", "--seed", "5", "--time-limit", "1.5"]
        assert cvmpc(args) == 0
        runs.append(tray_states(read_bag(next(d.glob("*.mcap"))))[1])
    assert runs[0].shape == runs[1].shape and np.array_equal(runs[0], runs[1])
