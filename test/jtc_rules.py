"""An independent check of a ``trajectory_msgs/JointTrajectory`` against a stock ROS 2 Jazzy
``joint_trajectory_controller``'s documented rules (defaults: no partial goals, no non-zero end
velocity, no effort command interface), written from the rules, not from ``sim_bridge.jtc``.

``violations(msg, joint_names, now)`` lists what a JTC would reject (plus non-finite values, and
accelerations without velocities, which JTC accepts but samples as all-zero positions). Messages
are duck-typed: anything with the attributes of the ROS message works.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from typing import Any

FLOAT32_EPS = 1.1920928955078125e-07  # 2**-23


def _sec(t: Any) -> float:
    return t.sec + t.nanosec * 1e-9


def violations(msg: Any, joint_names: Sequence[str], now: float) -> list[str]:
    """Every rule ``msg`` breaks (empty: a JTC with ``joint_names`` accepts it at time ``now``)."""
    out: list[str] = []
    names = list(msg.joint_names)
    counts = Counter(names)
    for j in joint_names:
        if counts[j] != 1:
            out.append(f"joint {j} named {counts[j]} times (must be exactly once)")
    out += [f"unknown joint {n}" for n in names if n not in set(joint_names)]
    points = list(msg.points)
    if not points:
        return [*out, "no points"]
    times = [_sec(p.time_from_start) for p in points]
    out += [f"time_from_start not strictly increasing at point {i}"
            for i in range(1, len(times)) if not times[i] > times[i - 1]]
    for i, p in enumerate(points):
        if len(p.positions) != len(names):
            out.append(f"point {i}: {len(p.positions)} positions for {len(names)} joints")
        for field in ("velocities", "accelerations"):
            if len(getattr(p, field)) not in (0, len(names)):
                out.append(f"point {i}: {len(getattr(p, field))} {field} for {len(names)} joints")
        if len(p.effort):
            out.append(f"point {i}: effort given")
        if len(p.accelerations) and not len(p.velocities):
            out.append(f"point {i}: accelerations without velocities")
        values = [*p.positions, *p.velocities, *p.accelerations]
        if not all(math.isfinite(v) for v in values):
            out.append(f"point {i}: non-finite values")
    if any(abs(v) > FLOAT32_EPS for v in points[-1].velocities):
        out.append("last point not at rest")
    stamp = _sec(msg.header.stamp)
    if stamp != 0.0 and stamp + times[-1] < now:
        out.append(f"expired at receipt: ends at {stamp + times[-1]:.6f} < now {now:.6f}")
    return out
