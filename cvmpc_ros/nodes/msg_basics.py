"""The message basics every conversion shares (no graph): float seconds <-> ``builtin_interfaces``
Time / Duration, headers, checked vectors and poses. Part of :mod:`cvmpc_ros.nodes.conversions`,
which re-exports the public names (import them from there).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Pose
from std_msgs.msg import Header

from cvmpc_ros.errors import InputError

_NS = 1_000_000_000


# ---------------------------------------------------------------- time
def sec_to_time(t: float) -> Time:
    """Float seconds -> ``builtin_interfaces/Time`` (rounded to the nearest nanosecond).

    Raises:
        InputError: negative or non-finite ``t``.
    """
    t = float(t)
    if not math.isfinite(t) or t < 0.0:
        raise InputError(f"time stamp must be finite and >= 0, got {t}")
    ns = round(t * _NS)
    return Time(sec=ns // _NS, nanosec=ns % _NS)


def time_to_sec(stamp: Time) -> float:
    """``builtin_interfaces/Time`` -> float seconds."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def sec_to_duration(t: float) -> Duration:
    """Float seconds (may be negative) -> ``builtin_interfaces/Duration``."""
    t = float(t)
    if not math.isfinite(t):
        raise InputError(f"duration must be finite, got {t}")
    ns = round(t * _NS)
    return Duration(sec=ns // _NS, nanosec=ns % _NS)


def duration_to_sec(d: Duration) -> float:
    """``builtin_interfaces/Duration`` -> float seconds."""
    return float(d.sec) + float(d.nanosec) * 1e-9


def header(stamp: float | Time, frame_id: str = "") -> Header:
    """A ``std_msgs/Header`` (float seconds or a Time)."""
    return Header(stamp=stamp if isinstance(stamp, Time) else sec_to_time(stamp), frame_id=frame_id)


def finite_vector(v: object, n: int, name: str) -> np.ndarray:
    """``v`` as a finite (n,) float64 array (InputError naming ``name`` otherwise)."""
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (n,):
        raise InputError(f"{name}: expected shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: non-finite values {a.tolist()}")
    return a


def pose(position: Sequence[float] | np.ndarray, quat_wxyz: Sequence[float] | np.ndarray) -> Pose:
    """(position (3,), quaternion w-x-y-z) -> ``geometry_msgs/Pose`` (x-y-z-w)."""
    p = finite_vector(position, 3, "position")
    w, x, y, z = finite_vector(quat_wxyz, 4, "quaternion").tolist()
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = p.tolist()
    o = msg.orientation
    o.w, o.x, o.y, o.z = w, x, y, z
    return msg
