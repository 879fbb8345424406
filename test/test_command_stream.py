"""The bridge's 1 kHz interpolation (ruckig) and phase-locked command stream, without ROS."""

from __future__ import annotations

import numpy as np
import pytest

from cvmpc_ros.errors import InputError
from cvmpc_ros.robot.config import load_panda_config
from sim_bridge.command_stream import CommandStream, StreamConfig
from sim_bridge.interpolator import BRAKE, COAST, HOLD, InterpolatorLimits, JointInterpolator, velocity_lead

H = 0.001  # [s] physics step
T = 0.02  # [s] control period
NS = 20  # steps per period


@pytest.fixture(scope="module")
def limits() -> InterpolatorLimits:
    lim = load_panda_config().limits
    return InterpolatorLimits(np.asarray(lim.velocity), np.asarray(lim.acceleration), np.asarray(lim.jerk))


def _derivs(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v = np.diff(q, axis=0) / H
    a = np.diff(v, axis=0) / H
    j = np.diff(a, axis=0) / H
    return v, a, j


def test_command_is_reached_at_the_duration_and_then_coasts(limits: InterpolatorLimits) -> None:
    it = JointInterpolator(limits, H)
    q0 = np.linspace(-0.5, 0.5, 7)
    it.reset(q0)
    ddq = np.full(7, 2.0)
    dq = ddq * T
    q = q0 + 0.5 * ddq * T**2
    assert it.command(q, dq, ddq, T)
    qs, _, _ = it.advance(NS)
    assert it.n_ruckig == 0  # a feasible command: the exact quintic
    np.testing.assert_allclose(qs[0], q0, atol=1e-12)  # the first sample is the current state
    np.testing.assert_allclose(it.q, q, atol=1e-9)  # reached after exactly one period
    np.testing.assert_allclose(it.dq, dq, atol=1e-9)
    np.testing.assert_allclose(it.ddq, ddq, atol=1e-6)
    # no new command: the acceleration is kept for 40 ms (coast_hold), then ramps to zero within
    # the jerk limit, and the velocity holds
    qc, dqc, ddqc = it.advance(100)
    assert it.mode == COAST
    np.testing.assert_allclose(ddqc[:40], np.broadcast_to(ddq, (40, 7)), atol=1e-9)
    np.testing.assert_allclose(ddqc[-10:], 0.0, atol=1e-9)
    np.testing.assert_allclose(dqc[-1], dqc[-10], atol=1e-12)
    assert np.all(np.abs(np.diff(ddqc, axis=0)) / H <= limits.jerk * (1 + 1e-6))
    assert np.all(np.diff(qc[:, 0]) > 0.0)


def test_a_jump_is_smoothed_within_velocity_acceleration_and_jerk_limits(limits: InterpolatorLimits) -> None:
    it = JointInterpolator(limits, H)
    q0 = np.zeros(7)
    it.reset(q0)
    target = np.full(7, 0.3)  # 0.3 rad in one 20 ms period: far beyond the limits
    assert it.command(target, np.zeros(7), np.zeros(7), T)
    q, _, _ = it.advance(1000)
    assert it.n_ruckig == 1  # the quintic would leave the limits: ruckig
    np.testing.assert_allclose(q[-1], target, atol=1e-9)  # reached, later than asked
    v, a, j = _derivs(q)
    tol = 1.0 + 1e-3
    assert np.all(np.abs(v) <= limits.velocity * tol)
    assert np.all(np.abs(a) <= limits.acceleration * tol)
    assert np.all(np.abs(j) <= limits.jerk * tol * 1.01)
    t_reach = int(np.argmax(np.all(np.abs(q - target) < 1e-9, axis=1))) * H
    assert t_reach > 0.1, f"reached after {t_reach:.3f} s"


def test_brake_stops_within_the_scaled_acceleration(limits: InterpolatorLimits) -> None:
    it = JointInterpolator(limits, H, brake_acceleration_scale=0.5)
    it.reset(np.zeros(7))
    assert it.command(np.full(7, 0.3), np.full(7, 1.0), np.zeros(7), 0.5)
    it.advance(450)
    assert np.abs(it.dq).max() > 0.5
    it.brake()
    assert it.mode == BRAKE
    _, dq, ddq = it.advance(800)
    assert it.mode == HOLD
    np.testing.assert_allclose(it.dq, 0.0, atol=1e-12)
    assert np.all(np.abs(ddq) <= 0.5 * limits.acceleration * (1 + 1e-6))
    # all joints stop together (time-synchronised): they reach rest at the same sample
    stopped = np.abs(dq) < 1e-9
    first = stopped.argmax(axis=0)
    assert first.max() - first.min() <= 1


def _feed(stream: CommandStream, traj: list[tuple[np.ndarray, np.ndarray, np.ndarray]], arrivals: np.ndarray,
          chunk: int = 2) -> np.ndarray:
    """Push command k when the simulation passes arrivals[k] [steps]; advance in chunks; all q samples."""
    out = []
    k = 0
    total = int(arrivals[-1]) + 10 * NS
    while stream.steps < total:
        while k < len(traj) and arrivals[k] <= stream.steps:
            stream.push(*traj[k], stamp=0.0)
            k += 1
        out.append(stream.advance(chunk)[0])
    return np.concatenate(out)


def _trajectory(n: int, q0: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Targets at the end of each period of a smooth rest-to-rest motion (exact derivatives)."""
    out = []
    w = np.pi / (n * T)
    for k in range(1, n + 1):
        t = k * T
        s = 0.5 * (1.0 - np.cos(w * t))
        ds = 0.5 * w * np.sin(w * t)
        dds = 0.5 * w**2 * np.cos(w * t)
        amp = np.linspace(0.2, 0.5, 7)
        out.append((q0 + amp * s, amp * ds, amp * dds))
    return out


@pytest.mark.parametrize("offset", [0, 3, 10, 17, 19])
def test_jittered_commands_lock_mid_period_and_none_is_lost(limits: InterpolatorLimits, offset: int) -> None:
    """Commands every 20 ms with +-3 ms delivery jitter, starting at any phase of the grid: after
    the phase lock none is coasted over or dropped and the motion stays smooth."""
    rng = np.random.default_rng(offset)
    q0 = np.zeros(7)
    stream = CommandStream(JointInterpolator(limits, H), StreamConfig(period_steps=NS, timestep=H, timeout=0.1))
    stream.reset(q0, t0=0.0)
    n = 100
    traj = _trajectory(n, q0)
    arrivals = offset + NS * np.arange(n) + rng.integers(-3, 4, size=n)
    arrivals = np.maximum.accumulate(np.maximum(arrivals, 0))
    q = _feed(stream, traj, arrivals)[: int(arrivals[-1]) + 2 * NS]  # until the last command is done
    st = stream.stats
    assert st.consumed == n and st.dropped == 0
    assert st.gaps <= 1, f"coasted over {st.gaps} periods (phase shifts {st.phase_shifts})"
    _, a, _ = _derivs(q)
    a_ref = max(float(np.abs(c[2]).max()) for c in traj)
    # the reference acceleration peaks at ~0.62 rad/s^2 x amp; the interpolated one stays close
    # (the quintic segments reproduce it; the start from rest and the phase lock add < 1 rad/s^2)
    assert np.abs(a).max() < a_ref + 1.0, f"max |ddq| {np.abs(a).max():.2f} vs reference {a_ref:.2f}"


def test_silence_brakes_after_the_timeout(limits: InterpolatorLimits) -> None:
    stream = CommandStream(JointInterpolator(limits, H), StreamConfig(period_steps=NS, timestep=H, timeout=0.1))
    stream.reset(np.zeros(7), t0=5.0)
    traj = _trajectory(50, np.zeros(7))[:10]  # accelerating, then the commands stop
    for c in traj:
        stream.push(*c, stamp=0.0)
        stream.advance(NS)
    assert stream.interp.mode != HOLD
    stream.advance(100)  # the timeout passes
    assert stream.stats.brakes == 1
    stream.advance(1000)
    assert stream.interp.mode == HOLD
    np.testing.assert_allclose(stream.interp.dq, 0.0, atol=1e-12)


def test_a_full_queue_drops_the_oldest(limits: InterpolatorLimits) -> None:
    stream = CommandStream(JointInterpolator(limits, H), StreamConfig(period_steps=NS, timestep=H, max_queue=2))
    stream.reset(np.zeros(7), t0=0.0)
    for c in _trajectory(50, np.zeros(7))[:5]:
        stream.push(*c, stamp=0.0)
    assert stream.stats.dropped == 3 and len(stream.queue) == 2


def test_a_late_command_runs_over_the_rest_of_its_segment(limits: InterpolatorLimits) -> None:
    """A fast stream (up to 1.7 rad/s, 6 rad/s^2): command 15 arrives 6 ms after the boundary it was
    due at (the phase is locked mid-period). It runs over the remaining 14 ms from where the arm
    coasted (holding the last acceleration): the motion stays on the grid and nearly unchanged."""
    q0 = np.zeros(7)
    n = 45
    traj = [(2.0 * q, 2.0 * dq, 2.0 * ddq) for q, dq, ddq in _trajectory(n, q0)]
    runs = []
    for late in (False, True):
        stream = CommandStream(JointInterpolator(limits, H), StreamConfig(period_steps=NS, timestep=H))
        stream.reset(q0, t0=0.0)
        arrivals = 10 + NS * np.arange(n)
        if late:
            arrivals[15] += 16  # 6 ms past the boundary at 20 * 16
        runs.append((_feed(stream, traj, arrivals)[: int(arrivals[-1]) + 2 * NS], stream.stats))
    (q_ok, st_ok), (q_late, st_late) = runs
    assert st_ok.late == 0 and st_late.late == 1 and st_late.consumed == n and st_late.gaps == 0
    _, a_ok, _ = _derivs(q_ok)
    _, a_late, _ = _derivs(q_late)
    a_ref = max(float(np.abs(c[2]).max()) for c in traj)
    assert a_ref > 5.0
    assert np.abs(a_late - a_ok).max() < 0.5, f"{np.abs(a_late - a_ok).max():.2f} rad/s^2"
    end = NS * (n + 1)
    np.testing.assert_allclose(q_late[end], q_ok[end], atol=1e-9)  # back on the same grid and path


def test_semi_implicit_commands_need_the_half_period_velocity_lead(limits: InterpolatorLimits) -> None:
    """Commands integrated by semi-implicit Euler at T (how this package's controllers integrate):
    with dq + T/2 ddq as the velocity they mean, a constant acceleration is reproduced exactly;
    taken literally, every period overshoots it about threefold."""
    a = np.full(7, 2.0)
    peaks = {}
    for convention in ("semi_implicit", "exact"):
        it = JointInterpolator(limits, H, velocity_lead=velocity_lead(convention, T))
        q, dq = np.zeros(7), np.zeros(7)
        it.reset(q)
        # start already moving at a constant acceleration: the state of the continuous motion
        it.q, it.dq, it.ddq = q.copy(), dq + 0.5 * T * a, a.copy()
        acc = []
        for _ in range(20):
            dq = dq + T * a
            q = q + T * dq
            assert it.command(q, dq, a, T)
            acc.append(it.advance(NS)[2])
        peaks[convention] = float(np.abs(np.concatenate(acc)).max())
    assert peaks["semi_implicit"] == pytest.approx(2.0, rel=1e-6)
    assert peaks["exact"] > 2.5 * 2.0
    with pytest.raises(InputError, match="semi_implicit, exact"):
        velocity_lead("midpoint", T)


def test_a_ruckig_segment_ending_in_an_acceleration_coasts_on_without_a_jump(limits: InterpolatorLimits) -> None:
    """A command the quintic cannot reach in 20 ms (ruckig) that ends with an acceleration: the
    coast after it continues from its end (it once restarted from the segment's start)."""
    it = JointInterpolator(limits, H)
    it.reset(np.zeros(7))
    assert it.command(np.full(7, 0.05), np.full(7, 0.5), np.full(7, 2.0), T)
    assert it.n_ruckig == 1
    q, dq, _ = it.advance(400)
    steps = np.abs(np.diff(q, axis=0))
    assert np.all(steps <= limits.velocity * H * (1 + 1e-6)), f"a {steps.max():.4f} rad step in 1 ms"
    assert np.all(np.abs(dq) <= limits.velocity)
