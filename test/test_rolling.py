"""The rolling trajectories the controller sends, against the rules of a stock JTC and its executor.

The messages come from the real controller loop (mpc-friction driving to a goal); the robot side is
the emulated joint_trajectory_controller (sim_bridge.jtc) and, for the stop, the MuJoCo simulator.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest
import torch
from jtc_rules import violations

from cvmpc_ros.control.factory import make_controller
from cvmpc_ros.control.loop import ControlLoop, LoopConfig
from cvmpc_ros.control.rolling import start_on_arrival
from cvmpc_ros.evaluation.episode import CLOCK_START
from cvmpc_ros.nodes.conversions import to_joint_trajectory_msg
from sim_bridge.jtc import JtcConfig, TrajectoryExecutor

GOAL = np.array([0.55, 0.25, 0.50])  # [m]
H = 0.001  # [s] JTC update period
T = 0.02  # [s] control period


def _messages(name: str, n: int) -> tuple[Any, list[Any]]:
    """n periods of the controller loop (lockstep: the measured state is the desired one)."""
    ctl = make_controller(name, "cube")
    q0 = ctl.panda.config.home_q("center")
    ctl.reset(q0)
    loop = ControlLoop(ctl, ctl.planner(), LoopConfig(sync=True))
    assert loop.on_goal(GOAL, "world") == ""
    ticks = []
    q, dq = q0, np.zeros(7)
    for k in range(n):
        t = CLOCK_START + k * T
        loop.on_joint_state(q, dq, t, t)
        tk = loop.tick(t, t)
        assert tk is not None
        loop.published(t)
        ticks.append(tk)
        q, dq, _ = loop.planner.desired(t + T)
    return ctl, ticks


@pytest.fixture(scope="module")
def run() -> tuple[Any, list[Any]]:
    return _messages("mpc-friction", 60)


def _tick_time(tk: Any) -> float:
    """[s] when the loop computed ``tk`` (mid-period: the grid starts 1.5 periods before the first tick)."""
    return CLOCK_START + (tk.k - 1) * T


def _execute(ctl: Any, arrivals: list[tuple[float, Any]], t_end: float) -> np.ndarray:
    """The executor's desired (q, dq, ddq) at every update from CLOCK_START to t_end, messages handed
    over at their arrival times: (n, 3, nq)."""
    ex = TrajectoryExecutor(JtcConfig(joint_names=tuple(ctl.panda.config.joint_names), update_period=H))
    q0 = ctl.panda.config.home_q("center")
    ex.reset(q0, CLOCK_START)
    arrivals = sorted(arrivals, key=lambda a: a[0])
    out = []
    i = 0
    n = round((t_end - CLOCK_START) / H)
    for j in range(1, n):
        t = CLOCK_START + j * H
        while i < len(arrivals) and arrivals[i][0] <= t - H / 2:
            ex.receive(arrivals[i][1], now=arrivals[i][0])
            i += 1
        out.append(np.stack(ex.update(t, q0, np.zeros(7))))
    return np.array(out)


def test_every_message_is_accepted_by_a_stock_jtc(run: tuple[Any, list[Any]]) -> None:
    ctl, ticks = run
    names = list(ctl.panda.config.joint_names)
    assert any(tk.stepped and np.abs(tk.dq).max() > 0.1 for tk in ticks)  # it moves
    for tk in ticks:
        msg = to_joint_trajectory_msg(tk.trajectory, names)
        # arriving at the end of the budget of commit_periods 4: three periods after its period began
        t_arrive = _tick_time(tk) + 0.05
        assert violations(msg, names, now=t_arrive) == [], tk.k
        z = to_joint_trajectory_msg(start_on_arrival(tk.trajectory, t_arrive), names)
        assert violations(z, names, now=t_arrive) == [], tk.k


def test_consecutive_messages_agree_on_the_committed_knots(run: tuple[Any, list[Any]]) -> None:
    ctl, ticks = run
    D = ctl.spec.rolling.commit_periods
    for a, b in itertools.pairwise(ticks):
        ta, tb = a.trajectory, b.trajectory
        assert b.k == a.k + 1 and tb.stamp == pytest.approx(ta.stamp + T)
        # b's first D knots are a's knots k+1 .. k+D: bit for bit
        np.testing.assert_array_equal(tb.positions[:D], ta.positions[1:D + 1])
        np.testing.assert_array_equal(tb.velocities[:D], ta.velocities[1:D + 1])
        np.testing.assert_array_equal(tb.accelerations[:D], ta.accelerations[1:D + 1])
        assert not np.any(tb.velocities[-1]) and not np.any(tb.accelerations[-1])  # ends at rest


def test_late_jittered_and_lost_messages_change_nothing(run: tuple[Any, list[Any]]) -> None:
    """Delivered at their tick (lockstep) or up to 25 ms later (a 15 ms step and 10 ms on the way)
    with every 5th lost: the JTC's desired trajectory is the same at every 1 kHz update. (The tick
    lies mid-period; with commit_periods 4 the budget ends 1.5 periods after it when the message
    before was lost.)"""
    ctl, ticks = run
    rng = np.random.default_rng(3)
    t_end = CLOCK_START + len(ticks) * T
    on_time = [(_tick_time(tk), tk.trajectory) for tk in ticks]
    late = [(t + float(rng.uniform(0.0, 0.025)), tr) for i, (t, tr) in enumerate(on_time) if i % 5 != 4]
    a = _execute(ctl, on_time, t_end)
    b = _execute(ctl, late, t_end)
    assert np.abs(a[:, 1]).max() > 0.1  # moving
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
    # starting on arrival instead (zero stamps) does depend on the delivery
    zero = [(t, start_on_arrival(tr, t)) for t, tr in late]
    c = _execute(ctl, zero, t_end)
    assert np.abs(c - a).max() > 1e-6


def test_silence_ends_in_the_planned_stop(run: tuple[Any, list[Any]]) -> None:
    """The controller falls silent mid-motion: the robot runs the last plan and its braking tail to
    rest, within the tail's joint limits, with the tray inside the object's friction cone."""
    ctl, ticks = run
    cut = 30
    arrivals = [(_tick_time(tk) + 0.01, tk.trajectory) for tk in ticks[:cut]]
    des = _execute(ctl, arrivals, CLOCK_START + 4.0)
    q, dq, ddq = des[:, 0], des[:, 1], des[:, 2]
    assert np.abs(dq[cut * 20]).max() > 0.1  # moving when it stopped hearing
    assert np.abs(dq[-1]).max() == 0.0 and np.abs(ddq[-1]).max() == 0.0  # at rest, held
    br = ctl.spec.braking
    a_max = np.asarray(ctl.panda.config.limits.acceleration)
    assert np.all(np.abs(ddq[cut * 20:]) <= a_max * max(br.acceleration_fraction, 1.0) + 1e-9)
    from cvmpc_ros.control.friction import FrictionConeModel
    from cvmpc_ros.robot.kinematics import TrayKinematics

    cone = next(c for c in ctl.rollout.costs if c.name == "friction_cone")
    model = FrictionConeModel(cone.model.obj, cone.model.cfg, dtype=torch.float64)
    kin = TrayKinematics(ctl.panda, dtype=torch.float64)
    tray = kin(*(torch.from_numpy(np.ascontiguousarray(x[cut * 20::5])) for x in (q, dq, ddq)))
    assert float(model.violation(tray).max()) < 1e-6


def test_braking_tail_is_exact_at_rest_and_within_its_limits() -> None:
    ctl = make_controller("mpc-goal", "cube")
    tail = ctl.planner().tail
    q0 = ctl.panda.config.home_q("center")
    rng = np.random.default_rng(0)
    for _ in range(5):
        v0, a0 = rng.uniform(-0.6, 0.6, 7), rng.uniform(-2.0, 2.0, 7)
        q, v, a = tail(q0, v0, a0)
        assert len(q) >= 2 and not np.any(v[-1]) and not np.any(a[-1])
        assert np.all(np.abs(a) <= tail.a_lim + 1e-9)
        # the knots of one C2 motion: a JTC quintic through them reproduces the Hermite stop
        from cvmpc_ros.control.braking import hermite_stop
        from cvmpc_ros.control.joint_trajectory import rolling, sample

        n = len(q)
        traj = rolling(0.0, T, np.vstack([q0, q]), np.vstack([v0, v]), np.vstack([a0, a]))
        s = np.linspace(0.0, 1.0, 101)
        qe, ve, ae, _ = hermite_stop(q0, v0, a0, n * T, s)
        qs, vs, as_, _ = sample(traj, 0.0, T + s * n * T)
        np.testing.assert_allclose(qs, qe, atol=1e-12)
        np.testing.assert_allclose(vs, ve, atol=1e-10)
        np.testing.assert_allclose(as_, ae, atol=1e-8)
    assert tail(q0, np.zeros(7), np.zeros(7))[0].shape == (0, 7)  # at rest already: nothing to add


def test_braking_tail_from_a_knot_accelerating_past_its_fractions_keeps_the_hard_limits() -> None:
    """A knot accelerating at 0.9 of the safety filter's limits (past the braking fractions, 0.5):
    no stop keeps the fractions, so the tail gives them up (``last_feasible`` False) but keeps the
    filter's limits, also at limit_fraction 0.5 (there the datasheet limits would allow twice as much)."""
    for f in (1.0, 0.5):
        ctl = make_controller("mpc-goal", "cube", limit_fraction=f)
        tail = ctl.planner().tail
        hard_a = ctl.safety.a_max
        np.testing.assert_allclose(tail.a_full, hard_a)
        q0 = ctl.panda.config.home_q("center")
        rng = np.random.default_rng(1)
        for _ in range(6):
            v0 = rng.uniform(-0.8, 0.8, 7) * f
            a0 = 0.9 * hard_a * rng.choice([-1.0, 1.0], 7)
            _, v, a = tail(q0, v0, a0)
            assert not tail.last_feasible and not np.any(v[-1])
            assert np.all(np.abs(a) <= hard_a + 1e-9), (f, np.abs(a).max(0) / hard_a)


def test_killed_controller_stops_the_arm_with_the_object_on_the_tray() -> None:
    """Lockstep physics: the controller stops mid-motion; the simulated arm follows the last
    message's plan and tail to rest, the cube slides under 2 mm."""
    from sim_bridge.jtc import OnClock
    from sim_bridge.simulator import Simulator

    ctl = make_controller("mpc-friction", "cube")
    sim = Simulator("cube")
    res = sim.reset(start="center")
    ctl.reset(res.q)
    loop = ControlLoop(ctl, ctl.planner(), LoopConfig(sync=True))
    ex = TrajectoryExecutor(JtcConfig(joint_names=tuple(ctl.panda.config.joint_names), update_period=H))
    ex.reset(res.q, res.time + CLOCK_START)
    assert loop.on_goal(GOAL, "world") == ""
    clocked = OnClock(ex, CLOCK_START)
    speed = 0.0
    for _ in range(40):  # 0.8 s: well into the motion
        t = res.time + CLOCK_START
        loop.on_joint_state(res.q, res.dq, t, t)
        tk = loop.tick(t, t)
        assert tk is not None
        ex.receive(tk.trajectory, now=t)
        res = sim.follow(clocked, sim.substeps)
        speed = float(np.abs(res.dq).max())
    assert speed > 0.2
    slip_before = res.slip
    for _ in range(100):  # 2 s of silence
        res = sim.follow(clocked, sim.substeps)
    assert float(np.abs(res.dq).max()) < 1e-3
    assert res.slip < 0.002, f"slip {res.slip * 1e3:.2f} mm (before the stop {slip_before * 1e3:.2f} mm)"


def test_late_and_early_ticks_send_the_same_messages() -> None:
    """Real-time ticks that come a period late, or twice in one period, send exactly the messages of
    an on-time schedule (a late tick sends the period it missed; an early one sends nothing)."""
    from cvmpc_ros.control.loop import ControlLoop, LoopConfig

    def run(times: list[float]) -> list[Any]:
        ctl = make_controller("mpc-goal", "cube")
        q0 = ctl.panda.config.home_q("center")
        ctl.reset(q0)
        loop = ControlLoop(ctl, ctl.planner(), LoopConfig(sync=False, stale_timeout=1.0))
        assert loop.on_goal(GOAL, "world") == ""
        out = []
        for t in times:  # joint states at 500 Hz: the newest one at or before the tick
            ts = CLOCK_START + 0.002 * np.floor((t - CLOCK_START) / 0.002 + 1e-9)
            q, dq = (q0, np.zeros(7)) if loop.planner.last is None else loop.planner.desired(ts)[:2]
            loop.on_joint_state(q, dq, ts, ts)
            tk = loop.tick(loop.robot_time(t), t)
            if tk is not None:
                out.append(tk)
        return out

    regular = [CLOCK_START + i * T for i in range(20)]
    # tick 8 fires 24 ms late (past the nominal time of tick 9, which follows at once); tick 12
    # fires twice in its period
    jittered = [*regular[:8], regular[8] + 1.2 * T, regular[8] + 1.25 * T, *regular[10:13], regular[12] + 0.4 * T,
                *regular[13:]]
    a, b = run(regular), run(jittered)
    assert [x.k for x in a] == [x.k for x in b] == list(range(1, 21))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.trajectory.positions, y.trajectory.positions)
        assert x.trajectory.stamp == y.trajectory.stamp


@pytest.mark.parametrize("robot", ["panda", "fr3"])
def test_braking_tail_keeps_the_position_and_velocity_limits(robot: str) -> None:
    """A knot with a large acceleration (the start of a fast move): a long Hermite stop keeps
    accelerating before it stops (v overshoots by about a0 T / 7, q by a0 T^2 / 12), so durations
    that leave the safety filter's position range or velocity bounds are not candidates. Every
    sampled state of the chosen stop is inside them (checked on a fine grid, not only the knots)."""
    from cvmpc_ros.control.braking import hermite_stop

    ctl = make_controller("mpc-goal", "cube", robot=robot)
    tail = ctl.planner().tail
    f = ctl.safety
    q0 = ctl.panda.config.home_q("center")
    rng = np.random.default_rng(1)
    for _ in range(20):
        a0 = rng.uniform(-1.0, 1.0, 7) * f.a_max
        lo_v, hi_v = f.velocity_bounds(q0)
        v0 = rng.uniform(0.3, 0.8, 7) * np.where(rng.uniform(size=7) < 0.5, lo_v, hi_v)
        q, v, a = tail(q0, v0, a0)
        n = len(q)
        assert not np.any(v[-1]) and not np.any(a[-1])  # still a stop to rest
        qs, vs, _, _ = hermite_stop(q0, v0, a0, n * T, np.linspace(0.0, 1.0, 201))
        assert np.all(qs >= f.lo - 1e-9) and np.all(qs <= f.hi + 1e-9), (n, qs.min(0), qs.max(0))
        lo, hi = f.velocity_bounds(qs)
        assert np.all(vs >= np.minimum(lo, v0) - 1e-9) and np.all(vs <= np.maximum(hi, v0) + 1e-9), n


def test_braking_tail_keeps_the_motion_bounds_near_the_box_edge() -> None:
    """The tray 15 cm from the box's +x face, moving towards it at 0.7 m/s: the gentlest object-safe
    stop (v0 T / 2 of travel) would leave the box + margin; with the motion bounds the tail takes the
    longest shorter stop that keeps them (every knot and mid-knot inside), without it leaves them."""
    from cvmpc_ros.control.braking import hermite_stop
    from cvmpc_ros.control.motion_bounds import MotionBounds, MotionBoundsConfig
    from cvmpc_ros.control.workspace import load_workspace
    from cvmpc_ros.robot.collision_spheres import load_spheres

    ctl = make_controller("mpc-goal", "cube")  # no object model: stops within the tray bound mu 0.2
    bounds = MotionBounds(MotionBoundsConfig(box_margin=0.03), ctl.panda, load_spheres(None), load_workspace())
    q0 = ctl.panda.config.home_q("center")
    z = torch.zeros(7)
    _, Jt = ctl.kin.forward_with_jacobian(torch.tensor(q0, dtype=torch.float32), z, z)
    J = Jt.double().numpy()
    v0 = np.linalg.pinv(J) @ np.array([0.7, 0.0, 0.0, 0.0, 0.0, 0.0])  # tray +x at 0.7 m/s, no rotation
    a0 = np.zeros(7)
    free, bounded = ctl.planner().tail, ctl.planner(bounds).tail
    assert bounds.excess(q0[None])[0] <= 0.0
    qf, _, _ = free(q0, v0, a0)
    qb, vb, ab = bounded(q0, v0, a0)
    assert np.max(bounds.excess(qf)) > 0.0  # the soft stop leaves the box + margin
    n = len(qb)
    assert n < len(qf) and not np.any(vb[-1]) and not np.any(ab[-1])
    fine, _, _, _ = hermite_stop(q0, v0, a0, n * T, np.arange(1, 2 * n + 1) / (2 * n))
    assert np.all(bounds.excess(fine) <= 1e-9)
    # the longest such: the next longer candidate of the ladder would leave
    longer = min(m for m in bounded.ladder if m > n)
    ql, _, _, _ = hermite_stop(q0, v0, a0, longer * T, np.arange(1, 2 * longer + 1) / (2 * longer))
    assert np.max(bounds.excess(ql)) > 0.0


def test_without_plan_keeps_the_committed_and_new_knots_and_brakes_from_the_new_one(panda) -> None:  # type: ignore[no-untyped-def]
    """RollingPlanner.without_plan: a step's message without the optimizer's planned knots holds the
    same committed knots and MPC knot (bit for bit), then a braking tail from that knot ending at
    rest; the next period's step message starts from the same knots as after the full message, so
    only a robot left without further messages moves differently."""

    def planner_after(trim: bool) -> tuple[Any, Any]:
        ctl = make_controller("mpc-friction", "cube", panda=panda)
        pl = ctl.planner(None)
        q0 = panda.config.home_q("center")
        ctl.reset(q0)
        ctl.mppi.reset(seed=0)
        ctl.set_goal(np.array([0.5, 0.2, 0.45]))
        pl.reset(q0, 0.0)
        plans = [pl.plan(k, step=True) for k in range(1, 6)]
        full = plans[-1]
        short = pl.without_plan(full) if trim else full
        return pl, (full, short)

    pl_a, (full, short) = planner_after(True)
    D = pl_a.cfg.commit_periods
    n = D + 1
    f, s_ = full.trajectory, short.trajectory
    for x, y in ((f.positions, s_.positions), (f.velocities, s_.velocities), (f.accelerations, s_.accelerations)):
        assert np.array_equal(x[:n], y[:n])
    assert not np.array_equal(f.positions[n:n + 2], s_.positions[n:n + 2])  # the plan is gone: braking
    assert not np.any(s_.velocities[-1]) and not np.any(s_.accelerations[-1])
    assert short.new is full.new and short.new_index == full.new_index
    pl_b, _ = planner_after(False)
    nxt_a, nxt_b = pl_a.plan(6, step=True).trajectory, pl_b.plan(6, step=True).trajectory
    assert np.array_equal(nxt_a.positions[:D], nxt_b.positions[:D])
    with pytest.raises(ValueError, match="just made"):
        pl_a.without_plan(full)  # not the last message any more


def test_a_step_budget_that_never_fits_runs_one_iteration_and_says_so(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Real time with a step budget too small for any second iteration: every step runs the
    optimizer's first iteration only, which gives exactly the messages of the same controller
    configured with one iteration (no budget), and the diagnostics count every step short."""
    one = tmp_path / "one.yaml"
    one.write_text("base: mpc-friction\nmppi: {iterations: 1}\n")

    def run(name: Any, budget: float) -> tuple[list[Any], dict[str, object]]:
        ctl = make_controller(name, "cube")
        q0 = ctl.panda.config.home_q("center")
        ctl.reset(q0)
        loop = ControlLoop(ctl, ctl.planner(step_budget=budget), LoopConfig(sync=True))
        assert loop.on_goal(GOAL, "world") == ""
        out, q, dq = [], q0, np.zeros(7)
        for k in range(15):
            t = CLOCK_START + k * T
            loop.on_joint_state(q, dq, t, t)
            tk = loop.tick(t, t)
            assert tk is not None
            out.append(tk)
            q, dq, _ = loop.planner.desired(t + T)
        return out, loop.diagnostics(CLOCK_START + 15 * T)[2]

    short, d_short = run("mpc-friction", 1e-9)
    ref, d_ref = run(one, float("inf"))
    assert d_short["steps"] == d_short["short_steps"] == 15
    assert d_ref["steps"] == 15 and d_ref["short_steps"] == 0  # one iteration is all it is configured for
    for x, y in zip(short, ref, strict=True):
        np.testing.assert_array_equal(x.trajectory.positions, y.trajectory.positions)
    full, d_full = run("mpc-friction", float("inf"))
    assert d_full["short_steps"] == 0
    assert not np.array_equal(full[-1].trajectory.positions, short[-1].trajectory.positions)
