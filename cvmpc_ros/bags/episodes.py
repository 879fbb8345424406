"""From an episode bag to what labeling needs: the tray-state sequence and the slip time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cvmpc_ros.bags.format import EVENT_SLIP, EVENT_TOPIC, TRAY_TOPICS
from cvmpc_ros.bags.reader import BagContents
from cvmpc_ros.bags.writer import BagError
from cvmpc_ros.evaluation.metrics import SLIP_LIMIT, failure_of
from cvmpc_ros.rotations import quat_wxyz_to_rotation


@dataclass(frozen=True)
class EpisodeStates:
    """The tray states of one episode at the control rate."""

    t_ns: np.ndarray  #: (T,) stamps [ns]
    states: np.ndarray  #: (T, 24) [p(3), R(9, row-major), v(3), w(3), a(3), alpha(3)], world frame
    slip_t_ns: int | None  #: when the episode's slip label fires (None: no slip)


def _stamp(msg: object) -> int:
    st = msg.header.stamp  # type: ignore[attr-defined]
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def tray_states(contents: BagContents) -> tuple[np.ndarray, np.ndarray]:
    """(t_ns (T,), states (T, 24)) from /tray/pose, /tray/twist, /tray/accel, joined on their stamps.

    Raises:
        BagError: the bag lacks a tray-state topic, or the three never share a stamp.
    """
    missing = [t for t in TRAY_TOPICS if t not in contents.channels or not contents.topic(t)]
    if missing:
        raise BagError(f"has no tray-state messages on {', '.join(missing)} (recorded topics: "
                       f"{', '.join(sorted(contents.channels)) or 'none'})", contents.path)
    pose = {_stamp(m): m for m in (x.decode() for x in contents.topic("/tray/pose"))}
    twist = {_stamp(m): m for m in (x.decode() for x in contents.topic("/tray/twist"))}
    accel = {_stamp(m): m for m in (x.decode() for x in contents.topic("/tray/accel"))}
    stamps = sorted(set(pose) & set(twist) & set(accel))
    if not stamps:
        raise BagError("its tray pose, twist and accel messages share no stamp", contents.path)
    out = np.zeros((len(stamps), 24), dtype=np.float64)
    for i, s in enumerate(stamps):
        ps, tw, ac = pose[s].pose, twist[s].twist, accel[s].accel
        o = ps.orientation
        R = quat_wxyz_to_rotation(o.w, o.x, o.y, o.z)
        out[i, 0:3] = (ps.position.x, ps.position.y, ps.position.z)
        out[i, 3:12] = R.reshape(-1)
        out[i, 12:15] = (tw.linear.x, tw.linear.y, tw.linear.z)
        out[i, 15:18] = (tw.angular.x, tw.angular.y, tw.angular.z)
        out[i, 18:21] = (ac.linear.x, ac.linear.y, ac.linear.z)
        out[i, 21:24] = (ac.angular.x, ac.angular.y, ac.angular.z)
    return np.array(stamps, dtype=np.int64), out


def sim_slip_time(contents: BagContents, limit: float = SLIP_LIMIT) -> int | None:
    """Log time [ns] of the first /sim/slip above ``limit`` [m] (ground truth), or None: the episode
    judge's slip failure (:func:`~cvmpc_ros.evaluation.metrics.failure_of`) fed the bridge's slip."""
    msgs = contents.topic("/sim/slip")
    if not msgs:
        raise BagError("has no /sim/slip messages: use --source operator for recorded demonstrations",
                       contents.path)
    for m in msgs:
        if failure_of(float(m.decode().data), slip_limit=limit):
            return m.log_time_ns
    return None


def operator_slip_time(contents: BagContents) -> int | None:
    """Stamp [ns] of the first ``~/mark_slip`` event, or None."""
    for m in contents.topic(EVENT_TOPIC):
        h = m.decode()
        if h.frame_id == EVENT_SLIP:
            return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)
    return None


def episode_states(contents: BagContents, source: str) -> EpisodeStates:
    t, x = tray_states(contents)
    slip = sim_slip_time(contents) if source == "sim" else operator_slip_time(contents)
    return EpisodeStates(t_ns=t, states=x, slip_t_ns=slip)


def slip_index(ep: EpisodeStates) -> int | None:
    """Index k of the transition (x_k, x_{k+1}) during which the slip label fired: the first
    state stamped at or after the slip time is x_{k+1}. None if no slip (or before the 2nd state)."""
    if ep.slip_t_ns is None:
        return None
    after = np.nonzero(ep.t_ns >= ep.slip_t_ns)[0]
    k1 = int(after[0]) if after.size else len(ep.t_ns) - 1
    return max(k1 - 1, 0)
