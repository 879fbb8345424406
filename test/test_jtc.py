"""The emulated joint_trajectory_controller (sim_bridge.jtc) and the JTC spline maths
(cvmpc_ros.control.joint_trajectory): rejections, spline degrees, replacement, holds, run()."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from jtc_rules import violations

from cvmpc_ros.control.joint_trajectory import (
    JointTrajectory,
    Point,
    RawPoint,
    RawTrajectory,
    interpolate,
    rolling,
    sample,
)
from sim_bridge.jtc import JtcConfig, TrajectoryExecutor, TrajectoryRejected, validate

NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))
NQ = len(NAMES)
DT = 0.001  # update period
P = 0.02  # control period of the rolling messages


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def _traj(rng: np.random.Generator, m: int = 6, stamp: float = 0.0, q0: np.ndarray | None = None) -> JointTrajectory:
    """A random rolling trajectory (all fields), ending at rest."""
    q = (np.zeros(NQ) if q0 is None else q0) + np.cumsum(rng.normal(0.0, 0.01, (m, NQ)), axis=0)
    dq = rng.normal(0.0, 0.3, (m, NQ))
    ddq = rng.normal(0.0, 2.0, (m, NQ))
    dq[-1] = 0.0
    return rolling(stamp, P, q, dq, ddq)


def _good_raw() -> RawTrajectory:
    return _traj(_rng(1), stamp=10.0).to_raw(NAMES)


def _with_point(raw: RawTrajectory, i: int, **changes: Any) -> RawTrajectory:
    pts = list(raw.points)
    pts[i] = dataclasses.replace(pts[i], **changes)
    return dataclasses.replace(raw, points=tuple(pts))


def _as_msg(raw: RawTrajectory) -> SimpleNamespace:
    """A duck-typed trajectory_msgs/JointTrajectory (stamps as sec/nanosec)."""

    def stamp(t: float) -> SimpleNamespace:
        ns = round(t * 1e9)
        return SimpleNamespace(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    return SimpleNamespace(
        joint_names=list(raw.joint_names), header=SimpleNamespace(stamp=stamp(raw.stamp)),
        points=[SimpleNamespace(time_from_start=stamp(p.time_from_start), positions=list(p.positions),
                                velocities=list(p.velocities), accelerations=list(p.accelerations),
                                effort=list(p.effort)) for p in raw.points])


NOW = 10.05  # validation time of the cases below (the good trajectory runs 10.02 .. 10.12)


def _bad_cases() -> list[tuple[str, RawTrajectory, str]]:
    g = _good_raw()
    p0 = g.points[0]
    last = len(g.points) - 1
    return [
        ("partial joints", dataclasses.replace(g, joint_names=NAMES[:6]),
         "Joints on incoming trajectory don't match the controller joints."),
        # JTC checks the joint count first: with all controller joints required, empty names fail it
        ("empty joint names", dataclasses.replace(g, joint_names=()),
         "Joints on incoming trajectory don't match the controller joints."),
        ("empty points", dataclasses.replace(g, points=()), "Empty trajectory received."),
        ("unknown joint", dataclasses.replace(g, joint_names=(*NAMES[:6], "elbow")),
         "Incoming joint elbow doesn't match the controller's joints."),
        ("end velocity", _with_point(g, last, velocities=(0.0, 0.0, 1e-6, 0.0, 0.0, 0.0, 0.0)),
         "Velocity of last trajectory point of joint panda_joint3 is not zero: 0.000001000000000"),
        ("expired", dataclasses.replace(g, stamp=9.9),
         "Received trajectory with non-zero start time (9.900000) that ends in the past (10.020000)"),
        ("time not increasing", _with_point(g, 2, time_from_start=p0.time_from_start * 2),
         "Time between points 1 and 2 is not strictly increasing, it is 0.040000 and 0.040000 respectively"),
        ("positions size", _with_point(g, 1, positions=p0.positions[:6]),
         "Mismatch between joint_names size (7) and positions (6) at point #1."),
        ("velocities size", _with_point(g, 1, velocities=(0.0,) * 8),
         "Mismatch between joint_names size (7) and velocities (8) at point #1."),
        ("accelerations size", _with_point(g, 0, accelerations=(0.0,)),
         "Mismatch between joint_names size (7) and accelerations (1) at point #0."),
        ("effort", _with_point(g, 1, effort=(0.0,) * 7),
         "Trajectories with effort fields are only supported for controllers using the 'effort' command "
         "interface."),
        ("non-finite (ours)", _with_point(g, 3, positions=(math.nan, *p0.positions[1:])),
         "Non-finite positions at point #3."),
        ("duplicate name (ours)", dataclasses.replace(g, joint_names=(NAMES[0], *NAMES[:6])),
         "Duplicate joint name(s) panda_joint1 on incoming trajectory."),
    ]


CFG = JtcConfig(NAMES)


def test_good_trajectory_passes_both_checks() -> None:
    g = _good_raw()
    traj = validate(g, CFG, NOW)
    assert traj.times.size == len(g.points) and traj.has_velocity.all() and traj.has_acceleration.all()
    assert violations(_as_msg(g), NAMES, NOW) == []
    # at the limits: end velocity within float32 eps, ending exactly now
    edge = _with_point(g, -1, velocities=(1e-7,) * 7)
    validate(edge, CFG, edge.stamp + edge.points[-1].time_from_start)
    assert violations(_as_msg(edge), NAMES, NOW) == []
    # a zero stamp never expires
    validate(dataclasses.replace(g, stamp=0.0), CFG, 1e6)


@pytest.mark.parametrize(("name", "raw", "reason"), _bad_cases(), ids=[c[0] for c in _bad_cases()])
def test_rejection(name: str, raw: RawTrajectory, reason: str) -> None:
    with pytest.raises(TrajectoryRejected) as e:
        validate(raw, CFG, NOW)
    assert e.value.reason == reason
    assert reason in str(e.value)
    # the independent checker flags it too
    assert violations(_as_msg(raw), NAMES, NOW), name
    # a rejected receive changes nothing
    rng = _rng(2)
    q0 = rng.normal(0.0, 0.5, NQ)
    a, b = TrajectoryExecutor(CFG), TrajectoryExecutor(CFG)
    for ex in (a, b):
        ex.reset(q0, 10.0)
        ex.receive(_traj(_rng(3), stamp=10.0, q0=q0), 10.0)
        ex.run(10.0 + DT, 30, q0, np.zeros(NQ))
    with pytest.raises(TrajectoryRejected):
        b.receive(raw, NOW)
    assert b.stats.rejected == 1 and b.stats.last_rejection == reason and b.stats.received == 1
    ra, rb = a.run(10.0 + 31 * DT, 200, q0, np.zeros(NQ)), b.run(10.0 + 31 * DT, 200, q0, np.zeros(NQ))
    for x, y in zip(ra, rb, strict=True):
        np.testing.assert_array_equal(x, y)


def test_validation_order() -> None:
    g = _good_raw()
    two = _with_point(dataclasses.replace(g, joint_names=(*NAMES[:6], "elbow")), -1, velocities=(1.0,) * 7)
    with pytest.raises(TrajectoryRejected, match="Incoming joint elbow"):
        validate(two, CFG, NOW)
    two = _with_point(_with_point(g, -1, velocities=(1.0,) * 7), 0, positions=(0.0,))
    with pytest.raises(TrajectoryRejected, match="Velocity of last trajectory point of joint panda_joint1"):
        validate(two, CFG, NOW)
    assert validate(_with_point(g, -1, velocities=(1.0,) * 7),
                    dataclasses.replace(CFG, allow_nonzero_velocity_at_trajectory_end=True), NOW).times.size == 6


def test_reordered_joint_names_accepted() -> None:
    g = _good_raw()
    perm = np.random.default_rng(4).permutation(NQ)
    shuffled = RawTrajectory(
        joint_names=tuple(NAMES[i] for i in perm), stamp=g.stamp,
        points=tuple(RawPoint(p.time_from_start, *(tuple(np.array(f)[perm].tolist())
                                                   for f in (p.positions, p.velocities, p.accelerations)))
                     for p in g.points))
    assert violations(_as_msg(shuffled), NAMES, NOW) == []
    a, b = validate(g, CFG, NOW), validate(shuffled, CFG, NOW)
    for f in ("times", "positions", "velocities", "accelerations", "has_velocity", "has_acceleration"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


def test_to_raw_round_trip_keeps_missing_fields() -> None:
    g = _with_point(_with_point(_good_raw(), 0, velocities=(), accelerations=()), 2, accelerations=())
    t = validate(g, CFG, NOW)
    assert t.has_velocity.tolist() == [False, True, True, True, True, True]
    assert t.has_acceleration.tolist() == [False, True, False, True, True, True]
    np.testing.assert_array_equal(t.velocities[0], 0.0)
    assert t.to_raw(NAMES) == g


# ---------------------------------------------------------------- spline degrees
def _pt(x: tuple[np.ndarray, ...], has_vel: bool, has_acc: bool) -> Point:
    return x[0], x[1], x[2], has_vel, has_acc


def _hermite(t_a: float, a: tuple[np.ndarray, ...], t_b: float, b: tuple[np.ndarray, ...], t: float,
             order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed form: the polynomial of degree 2*order+1 matching `order`+1 derivatives at both ends
    (order 0: linear, 1: cubic, 2: quintic), solved as a linear system."""
    deg = 2 * order + 1
    T, s = t_b - t_a, t - t_a

    def rows(x: float, d: int) -> np.ndarray:
        return np.array([math.perm(k, d) * x ** (k - d) if k >= d else 0.0 for k in range(deg + 1)])

    A = np.array([rows(0.0, d) for d in range(order + 1)] + [rows(T, d) for d in range(order + 1)])
    rhs = np.array([a[d] for d in range(order + 1)] + [b[d] for d in range(order + 1)])
    c = np.linalg.solve(A, rhs)
    return rows(s, 0) @ c, rows(s, 1) @ c, rows(s, 2) @ c


@pytest.mark.parametrize(("va", "aa", "vb", "ab", "order"), [
    (False, False, True, True, 0), (True, True, False, False, 0), (True, False, True, True, 1),
    (True, True, True, False, 1), (True, True, True, True, 2)])
def test_spline_degree_by_what_both_points_carry(va: bool, aa: bool, vb: bool, ab: bool, order: int) -> None:
    rng = _rng(5)
    a = tuple(rng.normal(0.0, 1.0, NQ) for _ in range(3))
    b = tuple(rng.normal(0.0, 1.0, NQ) for _ in range(3))
    t_a, t_b = 3.0, 3.037
    ts = np.linspace(t_a, t_b, 11)
    q, dq, ddq = interpolate(t_a, _pt(a, va, aa), t_b, _pt(b, vb, ab), ts)
    assert q.shape == (11, NQ)
    for k, t in enumerate(ts):
        eq, edq, eddq = _hermite(t_a, a, t_b, b, float(t), order)
        np.testing.assert_allclose(q[k], eq, atol=1e-10)
        np.testing.assert_allclose(dq[k], edq, atol=1e-8)
        np.testing.assert_allclose(ddq[k], eddq, atol=1e-5)
    # scalar t gives (nq,)
    assert interpolate(t_a, _pt(a, va, aa), t_b, _pt(b, vb, ab), 3.01)[0].shape == (NQ,)


def test_interpolate_outside_and_degenerate_cases() -> None:
    rng = _rng(6)
    a = tuple(rng.normal(0.0, 1.0, NQ) for _ in range(3))
    b = tuple(rng.normal(0.0, 1.0, NQ) for _ in range(3))
    slope = (b[0] - a[0]) / 0.5
    for t, pos in ((0.5, a[0]), (1.7, b[0])):  # outside [1, 1.5]: clamped and linear (as JTC)
        q, dq, ddq = interpolate(1.0, _pt(a, True, True), 1.5, _pt(b, True, True), t)
        np.testing.assert_allclose(q, pos, atol=1e-15)
        np.testing.assert_allclose(dq, slope, atol=1e-12)
        np.testing.assert_array_equal(ddq, 0.0)
    # accelerations without velocities: none of JTC's cases; JTC outputs zeros
    q, dq, ddq = interpolate(1.0, _pt(a, False, True), 1.5, _pt(b, False, True), 1.2)
    for x in (q, dq, ddq):
        np.testing.assert_array_equal(x, 0.0)


def _piecewise_cubic(rng: np.random.Generator, knots: int, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities, accelerations at `knots` knots T apart of the motion whose
    acceleration is linear between knots (random values), ending at rest."""
    acc = rng.normal(0.0, 3.0, (knots, NQ))
    acc[-1] = 0.0
    acc[-2] = 0.0
    v_end = np.sum(0.5 * T * (acc[1:] + acc[:-1]), axis=0)
    acc[-2] = -v_end / T  # makes the final velocity zero
    q, v = np.zeros((knots, NQ)), np.zeros((knots, NQ))
    q[0] = rng.normal(0.0, 0.5, NQ)
    for k in range(knots - 1):
        a0, j = acc[k], (acc[k + 1] - acc[k]) / T
        v[k + 1] = v[k] + a0 * T + j * T**2 / 2
        q[k + 1] = q[k] + v[k] * T + a0 * T**2 / 2 + j * T**3 / 6
    return q, v, acc


def _cubic_at(q: np.ndarray, v: np.ndarray, acc: np.ndarray, T: float, s: float) -> np.ndarray:
    k = min(max(int(s // T), 0), len(q) - 2)
    r = s - k * T
    j = (acc[k + 1] - acc[k]) / T
    return q[k] + v[k] * r + acc[k] * r**2 / 2 + j * r**3 / 6


def test_quintic_reproduces_a_cubic_in_time_trajectory() -> None:
    rng = _rng(7)
    q, v, acc = _piecewise_cubic(rng, 12, P)
    np.testing.assert_allclose(v[-1], 0.0, atol=1e-12)
    traj = rolling(0.0, P, q, v, acc)
    start = 5.0  # point k at 5 + (k + 1) P
    ts = start + P + np.linspace(0.0, 11 * P, 397)
    qs, _, _, seg_ = sample(traj, start, ts)
    seg = np.asarray(seg_)
    for t, qq in zip(ts, qs, strict=True):
        np.testing.assert_allclose(qq, _cubic_at(q, v, acc, P, t - start - P), rtol=0, atol=1e-12)
    assert seg[0] == 0 and np.all(np.diff(seg) >= 0)
    # past the end: the last point held
    q_end, dq_end, _, s_end = sample(traj, start, start + 1.0)
    np.testing.assert_array_equal(q_end, q[-1])
    np.testing.assert_array_equal(dq_end, v[-1])
    assert s_end == 11


def test_sample_mixed_fields_per_segment() -> None:
    rng = _rng(8)
    m = 4
    pos, vel, acc = (rng.normal(0.0, 1.0, (m, NQ)) for _ in range(3))
    traj = JointTrajectory(stamp=0.0, times=np.array([0.1, 0.2, 0.3, 0.4]), positions=pos, velocities=vel,
                           accelerations=acc, has_velocity=np.array([False, True, True, True]),
                           has_acceleration=np.array([False, False, True, True]))
    for i, order in ((0, 0), (1, 1), (2, 2)):
        t = 1.0 + 0.1 * (i + 1) + 0.037
        got = sample(traj, 1.0, t)
        ends = (pos[i], vel[i], acc[i]), (pos[i + 1], vel[i + 1], acc[i + 1])
        exp = _hermite(1.0 + 0.1 * (i + 1), ends[0], 1.0 + 0.1 * (i + 2), ends[1], t, order)
        for x, y in zip(got[:3], exp, strict=True):
            np.testing.assert_allclose(x, y, atol=1e-7)
        assert got[3] == i
    with pytest.raises(Exception, match="before the first point"):
        sample(traj, 1.0, 1.05)


# ---------------------------------------------------------------- executor
def _line(t: float | np.ndarray, x0: np.ndarray, v: np.ndarray) -> np.ndarray:
    return x0 + v * np.asarray(t)[..., None] if np.ndim(t) else x0 + v * t


def _line_traj(x0: np.ndarray, v: np.ndarray, stamp: float, first: int, m: int) -> JointTrajectory:
    """Points at stamp + k P (k = first .. first + m - 1) on x0 + v t, then one at rest 0.2 s later."""
    ks = np.arange(first, first + m)
    times = np.concatenate([ks * P, [(ks[-1] + 10) * P]])
    q = np.vstack([_line(stamp + ks * P, x0, v), _line(stamp + (ks[-1] + 10) * P, x0, v)])
    dq = np.vstack([np.tile(v, (m, 1)), np.zeros((1, NQ))])
    return JointTrajectory(stamp=stamp, times=times, positions=q, velocities=dq, accelerations=np.zeros_like(q),
                           has_velocity=np.ones(m + 1, bool), has_acceleration=np.ones(m + 1, bool))


def _run_updates(ex: TrajectoryExecutor, j0: int, n: int, q: np.ndarray) -> np.ndarray:
    return np.array([np.stack(ex.update(j * DT, q, np.zeros(NQ))) for j in range(j0, j0 + n)])


def test_replacement_agreeing_where_the_robot_is_changes_nothing() -> None:
    rng = _rng(9)
    q0 = rng.normal(0.0, 0.5, NQ)
    a = _traj(rng, m=10, stamp=1.0, q0=q0)  # points at 1.02 .. 1.20
    k = 4  # the robot is between point k (1.10) and k + 1 (1.12)
    tail = _traj(rng, m=5, q0=a.positions[k + 1])
    b = JointTrajectory(  # first point = a's point k: already in the past at arrival (1.105)
        stamp=1.0 + k * P, times=P * np.arange(1, 8), positions=np.vstack([a.positions[k:k + 2], tail.positions]),
        velocities=np.vstack([a.velocities[k:k + 2], tail.velocities]),
        accelerations=np.vstack([a.accelerations[k:k + 2], tail.accelerations]),
        has_velocity=np.ones(7, bool), has_acceleration=np.ones(7, bool))
    for interp in (True, False):
        cfg = dataclasses.replace(CFG, interpolate_from_desired_state=interp)
        ex1, ex2 = TrajectoryExecutor(cfg), TrajectoryExecutor(cfg)
        for ex in (ex1, ex2):
            ex.reset(q0, 1.0)
            ex.receive(a, 1.0)
            _run_updates(ex, 1001, 104, q0)  # up to 1.104
        ex2.receive(b, 1.1045)
        r1, r2 = _run_updates(ex1, 1105, 40, q0), _run_updates(ex2, 1105, 40, q0)  # 1.105 .. 1.144
        np.testing.assert_allclose(r2[:15], r1[:15], rtol=0, atol=1e-12)  # until 1.12: same segment
        assert np.abs(r2[20:] - r1[20:]).max() > 1e-4  # afterwards b's own tail
        assert ex2.stats.replaced == 1


def test_first_point_in_future_interpolate_from_desired_state() -> None:
    rng = _rng(10)
    x0, v = rng.normal(0.0, 0.5, NQ), rng.normal(0.0, 0.5, NQ)
    ex1, ex2 = TrajectoryExecutor(CFG), TrajectoryExecutor(CFG)
    a = _line_traj(x0, v, 2.0, 1, 30)
    for ex in (ex1, ex2):
        ex.reset(_line(2.0, x0, v), 2.0)
        ex.receive(a, 2.0)
        _run_updates(ex, 2001, 150, x0)  # up to 2.150, on the line since 2.02
    b = _line_traj(x0, v, 2.15, 2, 20)  # first point at 2.19, in the future
    ex2.receive(b, 2.1505)
    j_first = 2151
    r1, r2 = _run_updates(ex1, j_first, 40, x0), _run_updates(ex2, j_first, 40, x0)
    # the point before b is a's state at t_prev + DT = 2.151 stamped t_prev = 2.150 (JTC's
    # command_next_ / last_commanded_time_): the quintic to b's first point at 2.19 is the line plus
    # y(s) = v DT (1 - 10 u^3 + 15 u^4 - 6 u^5), u = s / (2.19 - 2.150): a jump of y(DT) ~ v DT.
    big_t = 2.19 - 2.150
    for i in range(40):
        s = (j_first + i) * DT - 2.150
        u = s / big_t
        y = v * DT * (1 - 10 * u**3 + 15 * u**4 - 6 * u**5)
        dy = v * DT * (-30 * u**2 + 60 * u**3 - 30 * u**4) / big_t
        np.testing.assert_allclose(r2[i, 0] - r1[i, 0], y, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r2[i, 1] - r1[i, 1], dy, rtol=0, atol=1e-10)
    jump = r2[0, 0] - r1[0, 0]
    assert np.all(np.abs(jump) <= np.abs(v) * DT) and np.all(np.abs(jump) >= 0.99 * np.abs(v) * DT)
    np.testing.assert_allclose(r1[0, 0], _line(j_first * DT, x0, v), atol=1e-12)


def test_first_point_in_future_from_measured_state() -> None:
    rng = _rng(11)
    x0, v = rng.normal(0.0, 0.5, NQ), rng.normal(0.0, 0.5, NQ)
    cfg = dataclasses.replace(CFG, interpolate_from_desired_state=False)
    ex = TrajectoryExecutor(cfg)
    ex.reset(_line(2.0, x0, v), 2.0)
    ex.receive(_line_traj(x0, v, 2.0, 1, 30), 2.0)
    _run_updates(ex, 2001, 150, x0)
    ex.receive(_line_traj(x0, v, 2.15, 2, 20), 2.1505)
    q_meas = _line(2.151, x0, v) + rng.normal(0.0, 0.01, NQ)
    dq_meas = v + rng.normal(0.0, 0.1, NQ)
    q, dq, ddq = ex.update(2.151, q_meas, dq_meas)
    np.testing.assert_allclose(q, q_meas, rtol=0, atol=1e-15)
    np.testing.assert_allclose(dq, dq_meas, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(ddq, 0.0)  # no measured accelerations: zeros (the first point has them)


def test_zero_stamp_starts_on_first_sample() -> None:
    rng = _rng(12)
    q0 = rng.normal(0.0, 0.5, NQ)
    traj = _traj(rng, m=6, q0=q0)
    ex = TrajectoryExecutor(CFG)
    ex.reset(q0, 0.0)
    _run_updates(ex, 1, 499, q0)  # holding until 0.499
    ex.receive(traj, 0.4995)  # stamp 0: starts at its first sample, the update at 0.5
    r = _run_updates(ex, 500, 200, q0)
    for k in range(6):  # point k at 0.5 + (k + 1) P
        i = 20 * (k + 1)
        np.testing.assert_allclose(r[i, 0], traj.positions[k], atol=1e-12)
        np.testing.assert_allclose(r[i, 1], traj.velocities[k], atol=1e-10)
    # the first sample: on the way from the point before (the hold, stamped 0.499) to point 0 at 0.52
    zero = np.zeros(NQ)
    first = interpolate(0.499, (q0, zero, zero, True, True), 0.52,
                        (traj.positions[0], traj.velocities[0], traj.accelerations[0], True, True), 0.5)
    for x, y in zip(r[0], first, strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)


def test_hold_after_end_keeps_carried_acceleration() -> None:
    rng = _rng(13)
    q0 = rng.normal(0.0, 0.5, NQ)
    traj = _traj(rng, m=4, stamp=1.0, q0=q0)
    acc = np.array(traj.accelerations)
    acc[-1] = 0.3
    traj = dataclasses.replace(traj, accelerations=acc)
    ex = TrajectoryExecutor(CFG)
    ex.reset(q0, 1.0)
    ex.receive(traj, 1.0)
    r = _run_updates(ex, 1001, 300, q0)
    end = round((1.0 + 4 * P) / DT) - 1000  # index of the update at the last point
    for row in r[end:]:
        np.testing.assert_array_equal(row[0], traj.positions[-1])
        np.testing.assert_array_equal(row[1], 0.0)
        np.testing.assert_array_equal(row[2], 0.3)  # as JTC: the last point's accelerations as carried
    assert ex.stats.timeouts == 0


def test_cmd_timeout_holds_the_measured_position() -> None:
    rng = _rng(14)
    q0 = rng.normal(0.0, 0.5, NQ)
    traj = _traj(rng, m=4, stamp=1.0, q0=q0)  # last point at 1.08
    cfg = dataclasses.replace(CFG, cmd_timeout=0.1)
    ex = TrajectoryExecutor(cfg)
    ex.reset(q0, 1.0)
    ex.receive(traj, 1.0)
    q_meas = traj.positions[-1] + rng.normal(0.0, 0.01, NQ)
    r = _run_updates(ex, 1001, 300, q_meas)  # 1.001 .. 1.300
    i_to = 1180 - 1000  # first update with t - 1.08 > 0.1: 1.181 (index 180); the hold from the next
    np.testing.assert_array_equal(r[i_to, 0], traj.positions[-1])
    for row in r[i_to + 1:]:
        np.testing.assert_array_equal(row[0], q_meas)
        np.testing.assert_array_equal(row[1:], 0.0)
    assert ex.stats.timeouts == 1 and ex.holding
    # a new trajectory ends the hold
    ex.receive(_traj(rng, m=3, q0=q_meas), 1.3)
    assert not ex.holding


def test_reset_holds_at_rest() -> None:
    q0 = _rng(15).normal(0.0, 0.5, NQ)
    ex = TrajectoryExecutor(CFG)
    ex.reset(q0, 3.0)
    np.testing.assert_array_equal(ex.desired[0], q0)
    r = _run_updates(ex, 3001, 50, q0 + 0.1)  # not following the measurement
    np.testing.assert_array_equal(r[:, 0], np.tile(q0, (50, 1)))
    np.testing.assert_array_equal(r[:, 1:], 0.0)


def test_trajectory_from_before_a_reset_is_ignored_not_rejected() -> None:
    """``not_before`` (a simulator's reset, its clock jumped from ~10 s to 101 s): a stamped
    trajectory whose first point lies before it is ignored even though it ends before ``now`` (the
    jump, not its sender, put it in the past); a malformed one is still rejected; a zero stamp or
    one stamped after the reset is taken."""
    q0 = _rng(17).normal(0.0, 0.5, NQ)
    ex = TrajectoryExecutor(CFG)
    ex.reset(q0, 101.0)
    old = _good_raw()  # 10.02 .. 10.12: wholly in the past at 101
    with pytest.raises(TrajectoryRejected, match="ends in the past"):
        validate(old, CFG, 101.0)
    assert ex.receive(old, 101.0, not_before=101.0 - 0.05) is False
    assert (ex.stats.ignored, ex.stats.rejected, ex.stats.received) == (1, 0, 0) and ex.holding
    with pytest.raises(TrajectoryRejected, match="not strictly increasing"):
        ex.receive(_with_point(old, 2, time_from_start=old.points[1].time_from_start), 101.0, not_before=100.95)
    assert (ex.stats.ignored, ex.stats.rejected) == (1, 1)
    assert ex.receive(_traj(_rng(18), stamp=101.0, q0=q0), 101.0, not_before=100.95) is True
    assert ex.receive(_traj(_rng(19), q0=q0), 101.0, not_before=100.95) is True  # stamp 0: "now"
    assert (ex.stats.ignored, ex.stats.received) == (1, 2)


@pytest.mark.parametrize("interp", [True, False])
def test_run_equals_n_updates(interp: bool) -> None:
    rng = _rng(16)
    cfg = dataclasses.replace(CFG, interpolate_from_desired_state=interp, cmd_timeout=0.05)
    q0 = rng.normal(0.0, 0.5, NQ)
    a, b = TrajectoryExecutor(cfg), TrajectoryExecutor(cfg)
    for ex in (a, b):
        ex.reset(q0, 0.0)
    j = 1
    for step in range(16):  # 50 Hz rolling messages, some late, some missing, then silence (timeout)
        q_m, dq_m = rng.normal(0.0, 0.5, NQ), rng.normal(0.0, 0.1, NQ)
        if step < 8 and step != 5:
            traj = _traj(rng, m=8, stamp=0.0 if step % 3 == 0 else j * DT - 0.003, q0=q0)
            for ex in (a, b):
                ex.receive(traj, j * DT - 0.0005)
        n = int(rng.integers(5, 60))
        ra = a.run(j * DT, n, q_m, dq_m)
        rb = np.array([np.stack(b.update(j * DT + i * DT, q_m, dq_m)) for i in range(n)])
        for k in range(3):
            np.testing.assert_array_equal(ra[k], rb[:, k])
        j += n
    assert a.stats == b.stats and a.stats.timeouts >= 1
    for x, y in zip(a.desired, b.desired, strict=True):
        np.testing.assert_array_equal(x, y)


def test_min_time_left_is_the_least_slack_of_stamped_receipts() -> None:
    """``stats.min_time_left``: end (stamp + last time_from_start) minus receipt time, the least over
    the accepted stamped trajectories; zero stamps (start on arrival) and rejections leave it."""
    q0 = _rng(20).normal(0.0, 0.5, NQ)
    ex = TrajectoryExecutor(CFG)
    ex.reset(q0, 10.0)
    assert ex.stats.min_time_left == math.inf
    ex.receive(_traj(_rng(21), q0=q0), 10.0)  # stamp 0: no slack to judge
    assert ex.stats.min_time_left == math.inf
    t1 = _traj(_rng(22), m=6, stamp=10.0, q0=q0)  # ends at 10.12
    ex.receive(t1, 10.05)
    assert ex.stats.min_time_left == pytest.approx(0.07, abs=1e-12)
    ex.receive(_traj(_rng(23), m=6, stamp=10.02, q0=q0), 10.03)  # 0.11 left: not less
    assert ex.stats.min_time_left == pytest.approx(0.07, abs=1e-12)
    with pytest.raises(TrajectoryRejected, match="ends in the past"):
        ex.receive(t1, 10.2)
    assert ex.stats.min_time_left == pytest.approx(0.07, abs=1e-12)
    ex.receive(t1, 10.11)
    assert ex.stats.min_time_left == pytest.approx(0.01, abs=1e-12)
