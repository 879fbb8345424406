"""``cvmpc demo``'s per-goal line from a bag: timed on the robot clock from the episode's reset and
judged as the demonstrator does, so that what the recorder happened to receive (log times, the
reset state or not, late messages from before the reset, the last poses) changes nothing."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cvmpc_ros.bags import messages as M
from cvmpc_ros.bags.format import TOPICS
from cvmpc_ros.bags.writer import BagWriter
from cvmpc_ros.cli.demo import RESET_JUMP_NS, episode_origin, summarize_bag
from cvmpc_ros.robot.config import load_panda_config

PERIOD = 20_000_000  #: [ns]
K = 40  #: periods of motion: 0.01 m each (0.5 m/s), then at rest on the goal
P_START = np.array([0.45, 0.0, 0.45])
DIR = np.array([0.0, 1.0, 0.0])
GOAL = P_START + DIR * 0.01 * K


def _quat_x(deg: float) -> np.ndarray:
    h = math.radians(deg) / 2.0
    return np.array([math.cos(h), math.sin(h), 0.0, 0.0])


def _state(k: int, q_home: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State k periods after the reset (k = 0: the reset): q, tray position, tray quaternion, object
    position on the tray (it creeps 0.01 mm a period, all the time)."""
    q = q_home if k == 0 else q_home + 1e-3 * min(k, K + 1)
    p = P_START + DIR * 0.01 * min(k, K)
    quat = _quat_x(5.0 if k == K // 2 else 0.0)
    return q, p, quat, np.array([1e-5 * k, 0.0, 0.0])


def _write_bag(path: Path, origin_ns: int, *, reset_state: bool, stale: bool, last: int, scramble_log: bool) -> None:
    panda = load_panda_config()
    names, q_home = list(panda.joint_names), panda.home_q("center")
    meta = {"goal": str([float(x) for x in GOAL]), "start": "center", "object": "cube"}
    msgs: list[tuple[str, object, int]] = []  # (topic, message, stamp)
    if stale:  # the previous episode's last states (tilted, far, slipped), reaching the bag late
        for j in (3, 2, 1):
            s = origin_ns - 100_000_000 - j * PERIOD
            q = q_home + 0.3
            msgs += [("/joint_states", M.joint_state(s, names, q, np.zeros(7)), s),
                     ("/sim/tray_pose", M.pose_stamped(s, "world", P_START + 0.2, _quat_x(30.0)), s),
                     ("/sim/object_pose", M.pose_stamped(s, "tray", np.array([0.03, 0.0, 0.0]), _quat_x(0.0)), s)]
    for k in range(0 if reset_state else 1, last + 1):
        s = origin_ns + k * PERIOD
        q, p, quat, p_obj = _state(k, q_home)
        for _ in range(2 if k == 0 else 1):  # the bridge republishes the reset state while idle
            msgs += [("/joint_states", M.joint_state(s, names, q, np.zeros(7)), s),
                     ("/sim/tray_pose", M.pose_stamped(s, "world", p, quat), s),
                     ("/sim/object_pose", M.pose_stamped(s, "tray", p_obj, _quat_x(0.0)), s)]
    rng = np.random.default_rng(0)
    with BagWriter(path, episode=meta) as w:
        for i, (topic, msg, s) in enumerate(msgs):
            log = int(rng.integers(0, 10**10)) if scramble_log else s + i  # a log time of its own
            w.write_msg(topic, TOPICS[topic], msg, log)


def test_episode_origin_cases() -> None:
    home = np.zeros(2)
    moved = np.ones(2)
    r = 5_120_000_000
    # the reset state recorded (twice), then motion
    st = np.array([r, r, r + PERIOD, r + 2 * PERIOD])
    assert episode_origin(st, np.array([home, home, moved, moved]), home, PERIOD) == r
    # no reset state: one period before the first state
    assert episode_origin(st[2:], np.array([moved, moved]), home, PERIOD) == r
    # late states of before the reset, then the jump, no reset state
    st2 = np.array([r - 160_000_000, r - 140_000_000, r + PERIOD, r + 2 * PERIOD])
    assert RESET_JUMP_NS < 140_000_000 - PERIOD
    assert episode_origin(st2, np.array([moved, moved, moved, moved]), home, PERIOD) == r
    # ... where an old state was still at the start configuration (a hold before the first goal)
    assert episode_origin(st2, np.array([home, home, moved, moved]), home, PERIOD) == r
    # nothing moved after the reset: its own stamp
    assert episode_origin(np.array([r, r]), np.array([home, home]), home, PERIOD) == r


def test_summary_depends_on_the_motion_only(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    origin = 101_000_000_000 + 3 * PERIOD  # any robot-clock offset
    clean = tmp_path / "clean.mcap"
    messy = tmp_path / "messy.mcap"
    _write_bag(clean, origin, reset_state=True, stale=False, last=K + 15, scramble_log=False)
    # no reset state, late pre-reset states, log times anywhere, the bag stopped 2 poses before the
    # streak's 5th (the recorder took the stop before them)
    _write_bag(messy, origin, reset_state=False, stale=True, last=K + 3, scramble_log=True)
    a, b = summarize_bag(clean), summarize_bag(messy)
    keys = ("reached", "outcome", "origin_s", "slip_mm", "time_s", "tilt_max_deg", "v_max")
    assert {k: a[k] for k in keys} == {k: b[k] for k in keys}
    # by hand: at rest from period K + 1 on (the step into K still moved 1 cm), so the streak starts
    # there; the figures stop at its first pose: slip 0.01 mm per period, the one tilted pose, 0.5 m/s
    assert a["outcome"] == "reached" and a["reached"]
    assert a["origin_s"] == pytest.approx(origin * 1e-9, abs=1e-12)
    assert a["time_s"] == pytest.approx((K + 1) * 0.02, abs=1e-12)
    assert a["slip_mm"] == pytest.approx(1e-2 * (K + 1), rel=1e-9)
    assert a["tilt_max_deg"] == pytest.approx(5.0, abs=1e-9)
    assert a["v_max"] == pytest.approx(0.5, rel=1e-9)
    assert len(a["t"]) == K + 2 and a["t"][0] == 0.0


def test_summary_of_a_timeout_and_with_an_old_slip(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    origin = 1_000_000_000
    bag = tmp_path / "t.mcap"
    _write_bag(bag, origin, reset_state=True, stale=False, last=K + 15, scramble_log=True)
    # a time limit before the goal is reached: a timeout at the first pose past it
    r = summarize_bag(bag, time_limit=0.5)
    assert r["outcome"] == "timeout" and not r["reached"] and math.isnan(r["time_s"])
    assert r["t"][-1] == pytest.approx(0.5, abs=1e-12)
    # the late states of before the reset (object 3 cm off) must not count as this goal's slip
    stale = tmp_path / "s.mcap"
    _write_bag(stale, origin, reset_state=True, stale=True, last=K + 15, scramble_log=False)
    assert summarize_bag(stale)["outcome"] == "reached"
