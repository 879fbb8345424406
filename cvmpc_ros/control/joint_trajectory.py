"""Joint trajectories as a stock ROS 2 ``joint_trajectory_controller`` (JTC, jazzy) samples them.

ROS-free (no rclpy, no MuJoCo): the controller builds its commands with these types, the
simulator's JTC emulation (:mod:`sim_bridge.jtc`) executes them, and the ROS conversions
(:mod:`cvmpc_ros.nodes.conversions`) turn them into ``trajectory_msgs/JointTrajectory``.

* :class:`RawPoint` / :class:`RawTrajectory` — a message as received: any joint order, any field
  sizes, unchecked.
* :class:`JointTrajectory` — validated (see :func:`sim_bridge.jtc.validate`), in the controller's
  joint order, as arrays; ``has_velocity`` / ``has_acceleration`` keep which fields each point
  carried, because the JTC's spline degree depends on it.
* :func:`interpolate` — JTC's ``interpolate_between_points``: between two points the spline is
  linear in position when either lacks velocities, cubic with positions + velocities on both,
  quintic with accelerations as well on both. (A pair carrying accelerations but not velocities
  matches none of JTC's cases: JTC then outputs all zeros; so does :func:`interpolate`.)
* :class:`Spline` — the per-segment polynomial coefficients of a whole trajectory, computed once,
  evaluated cheaply (Horner, element-wise, the same arithmetic for one time or many).
* :func:`sample` — the state of a trajectory at an absolute time past its first point.

Times are float seconds (JTC uses integer nanoseconds; the difference is below 1e-9 s).
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cvmpc_ros.errors import InputError

__all__ = [
    "JointTrajectory",
    "Point",
    "RawPoint",
    "RawTrajectory",
    "Spline",
    "interpolate",
    "rolling",
    "sample",
]


@dataclass(frozen=True)
class RawPoint:
    """One ``trajectory_msgs/JointTrajectoryPoint`` as received (fields of any size)."""

    time_from_start: float  #: [s]
    positions: tuple[float, ...]
    velocities: tuple[float, ...] = ()
    accelerations: tuple[float, ...] = ()
    effort: tuple[float, ...] = ()


@dataclass(frozen=True)
class RawTrajectory:
    """One ``trajectory_msgs/JointTrajectory`` as received."""

    joint_names: tuple[str, ...]
    stamp: float  #: [s] header.stamp; 0.0 = "start when first sampled"
    points: tuple[RawPoint, ...]


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """A validated trajectory in the controller's joint order (arrays are read-only)."""

    stamp: float  #: [s] header.stamp (0.0: start on first sample)
    times: np.ndarray  #: (M,) [s] time_from_start, strictly increasing
    positions: np.ndarray  #: (M, nq) [rad]
    velocities: np.ndarray  #: (M, nq) [rad/s]  (zeros where a point had none)
    accelerations: np.ndarray  #: (M, nq) [rad/s^2] (zeros where a point had none)
    has_velocity: np.ndarray  #: (M,) bool: the point carried velocities
    has_acceleration: np.ndarray  #: (M,) bool: the point carried accelerations

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=np.float64)
        pos = np.asarray(self.positions, dtype=np.float64)
        if times.ndim != 1 or times.size == 0 or pos.ndim != 2 or pos.shape[0] != times.size:
            raise InputError(f"JointTrajectory: times {times.shape} and positions {pos.shape} do not "
                             "describe M >= 1 points")
        fields = {"times": times, "positions": pos}
        for name in ("velocities", "accelerations"):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape != pos.shape:
                raise InputError(f"JointTrajectory: {name} has shape {a.shape}, positions {pos.shape}")
            fields[name] = a
        for name in ("has_velocity", "has_acceleration"):
            b = np.asarray(getattr(self, name), dtype=bool)
            if b.shape != times.shape:
                raise InputError(f"JointTrajectory: {name} has shape {b.shape}, times {times.shape}")
            fields[name] = b
        for name, a in fields.items():
            a = a.copy() if a is getattr(self, name) else a
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def nq(self) -> int:
        """Number of joints."""
        return int(self.positions.shape[1])

    def to_raw(self, joint_names: Sequence[str]) -> RawTrajectory:
        """The message form: ``joint_names`` in this order; a point's velocities / accelerations are
        empty where it carried none."""
        if len(joint_names) != self.nq:
            raise InputError(f"JointTrajectory.to_raw: {len(joint_names)} joint names for {self.nq} joints")
        pts = []
        for i in range(self.times.size):
            pts.append(RawPoint(
                time_from_start=float(self.times[i]),
                positions=tuple(self.positions[i].tolist()),
                velocities=tuple(self.velocities[i].tolist()) if self.has_velocity[i] else (),
                accelerations=tuple(self.accelerations[i].tolist()) if self.has_acceleration[i] else (),
            ))
        return RawTrajectory(joint_names=tuple(joint_names), stamp=float(self.stamp), points=tuple(pts))


def rolling(stamp: float, period: float, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> JointTrajectory:
    """Points k = 1..M at ``time_from_start`` k * ``period`` with (q, dq, ddq)[k-1], all carrying
    velocities and accelerations (quintic segments); q, dq, ddq are (M, nq)."""
    q = np.asarray(q, dtype=np.float64)
    m = q.shape[0] if q.ndim == 2 else 0
    if not period > 0.0:
        raise InputError(f"rolling: period must be > 0, got {period}")
    return JointTrajectory(
        stamp=float(stamp), times=period * np.arange(1, m + 1, dtype=np.float64), positions=q,
        velocities=np.asarray(dq, dtype=np.float64), accelerations=np.asarray(ddq, dtype=np.float64),
        has_velocity=np.ones(m, dtype=bool), has_acceleration=np.ones(m, dtype=bool))


# ---------------------------------------------------------------- polynomials
def _coefficients(dur: np.ndarray, pa: np.ndarray, va: np.ndarray, aa: np.ndarray, pb: np.ndarray,
                  vb: np.ndarray, ab: np.ndarray, has_vel: np.ndarray, has_acc: np.ndarray) -> np.ndarray:
    """Coefficients (S, 6, 3, nq) of S segments: [k, 0] of position, [k, 1] of velocity and [k, 2] of
    acceleration, in powers s**k of the time s since the segment's start.

    dur (S,) segment durations; p/v/a (S, nq) at both ends; has_vel / has_acc (S,) what *both* ends
    carry. A zero duration keeps only the start position (JTC leaves the other coefficients 0).
    """
    s_count, nq = pa.shape
    c = np.zeros((s_count, 6, nq))
    ok = dur != 0.0
    big_t = np.where(ok, dur, 1.0)[:, None]
    t2, t3, t4, t5 = big_t**2, big_t**3, big_t**4, big_t**5
    dp = pb - pa
    linear = ~has_vel & ~has_acc
    cubic = has_vel & ~has_acc
    quintic = has_vel & has_acc
    none = ~has_vel & has_acc  # JTC has no branch for this pair: its output stays all zero
    c[:, 0] = np.where(none[:, None], 0.0, pa)
    okc = ok[:, None]
    lin1 = np.where(okc, dp / big_t, 0.0)
    cub2 = np.where(okc, (3.0 * dp - (2.0 * va + vb) * big_t) / t2, 0.0)
    cub3 = np.where(okc, (-2.0 * dp + (va + vb) * big_t) / t3, 0.0)
    qu3 = np.where(okc, (20.0 * dp - (12.0 * va + 8.0 * vb) * big_t - (3.0 * aa - ab) * t2) / (2.0 * t3), 0.0)
    qu4 = np.where(okc, (-30.0 * dp + (16.0 * va + 14.0 * vb) * big_t + (3.0 * aa - 2.0 * ab) * t2)
                   / (2.0 * t4), 0.0)
    qu5 = np.where(okc, (12.0 * dp - 6.0 * (va + vb) * big_t - (aa - ab) * t2) / (2.0 * t5), 0.0)
    c[linear, 1] = lin1[linear]
    c[cubic, 1] = va[cubic]
    c[cubic, 2] = cub2[cubic]
    c[cubic, 3] = cub3[cubic]
    c[quintic, 1] = va[quintic]
    c[quintic, 2] = 0.5 * aa[quintic]
    c[quintic, 3] = qu3[quintic]
    c[quintic, 4] = qu4[quintic]
    c[quintic, 5] = qu5[quintic]
    out = np.zeros((s_count, 6, 3, nq))
    out[:, :, 0] = c
    k = np.arange(1, 6, dtype=np.float64)[None, :, None]
    out[:, :5, 1] = k * c[:, 1:]
    out[:, :4, 2] = k[:, :4] * (k[:, :4] + 1.0) * c[:, 2:]
    return out


def _horner(coef: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Evaluate coefficients (..., 6, 3, nq) at s (...,): element-wise, so the same arithmetic (and
    the same bits) whatever the batch size. Returns (..., 3, nq)."""
    s = s[..., None, None]
    r = coef[..., 5, :, :]
    for k in range(4, -1, -1):
        r = r * s + coef[..., k, :, :]
    return r


#: (pos, vel, acc, has_vel, has_acc): (nq,) array-likes and two flags
Point = tuple[Any, Any, Any, bool, bool]


def interpolate(t_a: float, a: Point, t_b: float, b: Point,
                t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """JTC's ``interpolate_between_points`` from point ``a`` at ``t_a`` to ``b`` at ``t_b``.

    ``a`` / ``b`` are (pos, vel, acc, has_vel, has_acc) with (nq,) arrays. Linear / cubic /
    quintic by what both points carry. Outside [t_a, t_b] the time is clamped and, as in JTC, the
    interpolation is linear there (position of the nearer end, velocity the mean slope,
    acceleration 0). ``t`` scalar -> (nq,) arrays; ``t`` (n,) -> (n, nq).
    """
    pa, va, aa = (np.asarray(x, dtype=np.float64)[None] for x in a[:3])
    pb, vb, ab = (np.asarray(x, dtype=np.float64)[None] for x in b[:3])
    dur = np.array([float(t_b) - float(t_a)])
    hv = np.array([bool(a[3]) and bool(b[3])])
    ha = np.array([bool(a[4]) and bool(b[4])])
    coef = _coefficients(dur, pa, va, aa, pb, vb, ab, hv, ha)[0]
    lin = _coefficients(dur, pa, va, aa, pb, vb, ab, np.zeros(1, bool), np.zeros(1, bool))[0]
    ts = np.atleast_1d(np.asarray(t, dtype=np.float64))
    s = ts - float(t_a)
    outside = (s < 0.0) | (s > dur[0])
    s_c = np.clip(s, 0.0, max(dur[0], 0.0))
    r = np.where(outside[:, None, None], _horner(np.broadcast_to(lin, (ts.size, *lin.shape)), s_c),
                 _horner(np.broadcast_to(coef, (ts.size, *coef.shape)), s_c))
    if np.ndim(t) == 0:
        return r[0, 0], r[0, 1], r[0, 2]
    return r[:, 0], r[:, 1], r[:, 2]


class Spline:
    """A trajectory's piecewise polynomials from absolute knot times, computed once.

    Segment j runs from ``knots[j]`` to ``knots[j + 1]`` (t in [knots[j], knots[j+1]), as JTC
    picks segments); at and after the last knot the last point is held (its position, and its
    velocity / acceleration as carried, zeros where it carried none). With ``before`` =
    (time, q, dq | None, ddq | None) segment 0 is JTC's segment from the "point before the
    trajectory" to the first point (``set_point_before_trajectory_msg``: missing velocities /
    accelerations become zeros when the first point carries them; if it is not before the first
    point, that segment has zero length and is never sampled).
    """

    def __init__(self, traj: JointTrajectory, start_time: float,
                 before: tuple[float, np.ndarray, np.ndarray | None, np.ndarray | None] | None = None):
        t_pts = float(start_time) + traj.times
        pos, vel, acc = traj.positions, traj.velocities, traj.accelerations
        hv, ha = traj.has_velocity, traj.has_acceleration
        if before is not None:
            t_b, q_b, dq_b, ddq_b = before
            hv_b = dq_b is not None or bool(hv[0])
            ha_b = ddq_b is not None or bool(ha[0])
            zero = np.zeros(traj.nq)
            pos = np.vstack([np.asarray(q_b, dtype=np.float64), pos])
            vel = np.vstack([zero if dq_b is None else np.asarray(dq_b, dtype=np.float64), vel])
            acc = np.vstack([zero if ddq_b is None else np.asarray(ddq_b, dtype=np.float64), acc])
            hv = np.concatenate([[hv_b], hv])
            ha = np.concatenate([[ha_b], ha])
            t_pts = np.concatenate([[min(float(t_b), float(t_pts[0]))], t_pts])
        dur = np.diff(t_pts)
        seg = _coefficients(dur, pos[:-1], vel[:-1], acc[:-1], pos[1:], vel[1:], acc[1:],
                            hv[:-1] & hv[1:], ha[:-1] & ha[1:])
        hold = np.zeros((1, 6, 3, traj.nq))
        hold[0, 0] = np.stack([pos[-1], vel[-1], acc[-1]])
        self.coef = np.concatenate([seg, hold])  #: (S + 1, 6, 3, nq); index S = hold
        self.knots = t_pts  #: (S + 1,) [s] absolute
        self._knot_list = t_pts.tolist()
        self.n_segments = int(dur.size)  #: S
        self.end_time = float(t_pts[-1])  #: [s] time of the last point
        self.first_point_time = float(t_pts[1] if before is not None else t_pts[0])

    def segment(self, t: float) -> int:
        """Index j of the segment containing t (S: holding the last point; -1: before the first knot)."""
        return bisect.bisect_right(self._knot_list, t) - 1

    def evaluate_at(self, js: np.ndarray, ts: np.ndarray) -> np.ndarray:
        """States (n, 3, nq) — q, dq, ddq — at times ts (n,) in segments js (n,) (js >= 0)."""
        s = ts - self.knots[js]
        return _horner(self.coef[js], s)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(states (n, 3, nq), segments (n,)) at times t (n,) >= knots[0]."""
        t = np.asarray(t, dtype=np.float64)
        js = np.searchsorted(self.knots, t, side="right") - 1
        if np.any(js < 0):
            raise InputError(f"Spline: time {float(t.min())} is before the first knot {float(self.knots[0])}")
        return self.evaluate_at(js, t), js


def sample(traj: JointTrajectory, start_time: float,
           t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int | np.ndarray]:
    """State (q, dq, ddq, segment) of ``traj`` started at ``start_time`` at absolute time(s) ``t``.

    ``t`` must be >= start_time + times[0] (before the first point the JTC interpolates from its
    "state before", which :class:`sim_bridge.jtc.TrajectoryExecutor` handles). ``segment`` is i
    for t in [t_i, t_{i+1}) and M - 1 past the end, where the last point is held. Scalar ``t``:
    (nq,) arrays and an int; (n,) ``t``: (n, nq) arrays and (n,) ints.
    """
    spline = Spline(traj, start_time)
    ts = np.atleast_1d(np.asarray(t, dtype=np.float64))
    if np.any(ts < spline.knots[0]):
        raise InputError(f"sample: time {float(ts.min())} is before the first point at {float(spline.knots[0])}")
    r, js = spline.evaluate(ts)
    if np.ndim(t) == 0:
        return r[0, 0], r[0, 1], r[0, 2], int(js[0])
    return r[:, 0], r[:, 1], r[:, 2], js
