"""Hardware-safe defaults of the controller loop, ROS-free on a fake clock: start disabled, a halt
that disables, a fraction of the acceleration and jerk limits on every sent knot, and every sent knot
inside the motion bounds (workspace box, table plane)."""

from __future__ import annotations

import dataclasses
import re
from typing import Any

import numpy as np
import pytest

from cvmpc_ros.control import loop as lp
from cvmpc_ros.control.controller import WaiterController
from cvmpc_ros.control.limits import scale_limits
from cvmpc_ros.control.loop import ControlLoop, LoopConfig
from cvmpc_ros.control.motion_bounds import MotionBounds, MotionBoundsConfig
from cvmpc_ros.control.spec import load_controller_spec
from cvmpc_ros.control.workspace import Workspace, load_workspace
from cvmpc_ros.errors import ConfigError
from cvmpc_ros.objects import load_object
from cvmpc_ros.robot.collision_spheres import load_spheres
from cvmpc_ros.robot.model import build_panda_model

DT = 0.02


@pytest.fixture(scope="module")
def panda():  # type: ignore[no-untyped-def]
    return build_panda_model()


def _controller(panda: Any, limit_fraction: float = 1.0) -> WaiterController:
    spec = scale_limits(load_controller_spec("mpc-goal"), limit_fraction)
    return WaiterController(spec, panda, load_object("cube"), load_workspace())


def _loop(panda: Any, cfg: LoopConfig, bounds: MotionBounds | None = None, limit_fraction: float = 1.0
          ) -> ControlLoop:
    ctl = _controller(panda, limit_fraction)
    loop = ControlLoop(ctl, ctl.planner(), cfg, bounds)
    q0 = panda.config.home_q("center")
    loop.on_joint_state(q0, np.zeros(7), 1.0, 1.0)
    assert loop.tick(1.0, 1.0) is not None
    return loop


class Robot:
    """A robot that tracks perfectly: its measured state is the desired one; t is its clock."""

    def __init__(self, loop: ControlLoop, t: float = 1.0):
        self.loop, self.t = loop, t
        self.sent: list[Any] = []

    def run(self, n: int, states: bool = True) -> list[Any]:
        out = []
        for _ in range(n):
            self.t += DT
            if states:
                q, dq, _ = self.loop.planner.desired(self.t)
                self.loop.on_joint_state(q, dq, self.t, self.t)
            tk = self.loop.tick(self.t, self.t)
            if tk is not None:
                out.append(tk)
        self.sent += out
        return out


def test_start_disabled_until_enabled(panda) -> None:  # type: ignore[no-untyped-def]
    loop = _loop(panda, LoopConfig(start_enabled=False))
    r = Robot(loop)
    assert not loop.enabled and loop.status == lp.IDLE and "~/enable" in loop.reason
    assert "disabled" in loop.on_goal(np.array([0.5, 0.2, 0.45]), "world")
    assert loop.status == lp.REJECTED_GOAL
    held = r.run(10)
    assert not any(tk.stepped for tk in held)
    q0 = panda.config.home_q("center")
    assert all(np.array_equal(tk.trajectory.positions, np.repeat(q0[None], len(tk.trajectory.times), 0))
               for tk in held)
    assert loop.set_enabled(True).startswith("enabled") and loop.enabled
    assert loop.on_goal(np.array([0.5, 0.2, 0.45]), "world") == ""
    moving = r.run(10)
    assert all(tk.stepped for tk in moving) and loop.status == lp.MOVING
    assert np.abs(moving[-1].dq).max() > 0.05
    # the simulation's default: enabled from the start
    assert _loop(panda, LoopConfig()).enabled


def test_halt_disables_until_enabled_and_a_new_goal(panda) -> None:  # type: ignore[no-untyped-def]
    loop = _loop(panda, LoopConfig(halt_disables=True))
    r = Robot(loop)
    assert loop.on_goal(np.array([0.5, 0.2, 0.45]), "world") == ""
    assert all(tk.stepped for tk in r.run(15))
    # the joint states stop: stale, halted and disabled
    r.t += 0.06
    tk = loop.tick(r.t, r.t)
    assert tk is not None and not tk.stepped and loop.status == lp.HALTED_STALE
    assert not loop.enabled and "halt_disables" in loop.reason and "~/enable" in loop.reason
    # fresh states alone do not resume, nor does a goal while disabled
    assert not any(tk.stepped for tk in r.run(3)) and loop.status == lp.HALTED_STALE
    assert "~/enable" in loop.reason
    assert "disabled" in loop.on_goal(np.array([0.5, 0.2, 0.45]), "world")
    assert not any(tk.stepped for tk in r.run(2))
    # enabling alone does not resume either: it waits for a new goal
    loop.set_enabled(True)
    assert loop.enabled and loop.motion == lp.HALTED_STALE and "enabled again" in loop.reason
    assert "no new joint state" in loop.reason  # the cause stays readable
    stopped = r.run(30)
    assert not any(tk.stepped for tk in stopped) and loop.planner.at_rest
    assert loop.on_goal(np.array([0.45, -0.1, 0.5]), "world") == ""
    resumed = r.run(5)
    assert all(tk.stepped for tk in resumed) and loop.status == lp.MOVING and loop.enabled


def test_halt_without_halt_disables_stays_enabled(panda) -> None:  # type: ignore[no-untyped-def]
    loop = _loop(panda, LoopConfig())
    r = Robot(loop)
    assert loop.on_goal(np.array([0.5, 0.2, 0.45]), "world") == ""
    r.run(5)
    r.t += 0.06
    loop.tick(r.t, r.t)
    assert loop.status == lp.HALTED_STALE and loop.enabled and "halt_disables" not in loop.reason
    r.run(2)
    assert loop.on_goal(np.array([0.5, 0.2, 0.45]), "world") == ""
    assert all(tk.stepped for tk in r.run(3))


def _accel_jerk(tks: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    """Per joint, the largest |acceleration| of any sent knot and |jerk| between consecutive knots."""
    a = np.max([np.abs(tk.trajectory.accelerations).max(0) for tk in tks], axis=0)
    j = np.max([(np.abs(np.diff(tk.trajectory.accelerations, axis=0)) / DT).max(0) for tk in tks], axis=0)
    return a, j


def test_limit_fraction_reaches_the_filter_the_plan_and_the_braking_tail(panda) -> None:  # type: ignore[no-untyped-def]
    """limit_fraction 0.5: the filter clamps a huge request at half the acceleration limit; the tail
    from a fast knot stops within half the file's braking fractions (a longer stop than at 1.0);
    every message of a drive and of its stale stop keeps half the acceleration and jerk limits."""
    lim = panda.config.limits
    a_max, j_max = np.array(lim.acceleration), np.array(lim.jerk)
    base = load_controller_spec("mpc-goal")
    half = _controller(panda, 0.5)
    f_a, f_j = base.safety.acceleration_fraction, base.safety.jerk_fraction
    np.testing.assert_allclose(half.safety.a_max, 0.5 * f_a * a_max)
    np.testing.assert_allclose(half.safety.j_max, 0.5 * f_j * j_max)
    q0 = panda.config.home_q("center")
    half.safety.reset()
    cmd = half.safety(q0, np.zeros(7), np.full(7, 1e3))
    np.testing.assert_allclose(cmd.ddq, 0.5 * f_a * a_max)  # acceleration-bound (jerk allows more in a period)
    # the tail of joint 1 turning at 1 rad/s (the tray at 0.5 m/s), with a tray friction bound (mu 2)
    # that leaves the stop to the joint limits: the halved limits need a longer stop, within them
    loose = dataclasses.replace(base, braking=dataclasses.replace(base.braking, mu=2.0))
    tails = []
    for f in (1.0, 0.5):
        ctl = WaiterController(scale_limits(loose, f), panda, load_object("cube"), load_workspace())
        tail = ctl.planner().tail
        np.testing.assert_allclose(tail.a_lim, f * base.braking.acceleration_fraction * a_max)
        np.testing.assert_allclose(tail.j_lim, f * base.braking.jerk_fraction * j_max)
        q, _, a = tail(q0, np.array([1.0, 0, 0, 0, 0, 0, 0]), np.zeros(7))
        assert np.all(np.abs(a) <= tail.a_lim + 1e-9) and tail.last_feasible
        tails.append(len(q))
    assert tails[1] > 1.5 * tails[0], tails
    # a drive: every sent knot within half the limits
    loop = _loop(panda, LoopConfig(), limit_fraction=0.5)
    r = Robot(loop)
    assert loop.on_goal(np.array([0.35, 0.35, 0.35]), "world") == ""
    drive = r.run(40)
    r.t += 0.06
    r.run(10, states=False)  # stale: the stop
    assert loop.status == lp.HALTED_STALE
    a, j = _accel_jerk(r.sent)
    assert np.all(a <= 0.5 * f_a * a_max + 1e-9) and np.all(j <= 0.5 * f_j * j_max + 1e-6)
    assert any(tk.stepped for tk in drive)
    with pytest.raises(ConfigError, match=r"\(0, 1\]") as e:
        scale_limits(base, 1.5)
    assert e.value.field == "limit_fraction"
    with pytest.raises(ConfigError):
        scale_limits(base, 0.0)


def _bounds(panda: Any, cfg: MotionBoundsConfig, ws: Workspace | None = None) -> MotionBounds:
    return MotionBounds(cfg, panda, load_spheres(), ws or load_workspace())


def test_motion_leaving_the_bounds_halts_before_any_sent_knot_leaves(panda) -> None:  # type: ignore[no-untyped-def]
    """A goal inside the goal box whose path crosses a narrower bounds box, then a goal whose path
    comes down to a raised table: the loop halts with halted-limit and the reason, and no message
    sent before the halt has a knot outside; with halt_disables the halt also disables. A goal the
    path to which keeps the bounds is reached without a halt."""
    ws = load_workspace()
    narrow = dataclasses.replace(ws, upper=(ws.upper[0], 0.1, ws.upper[2]))
    bounds = _bounds(panda, MotionBoundsConfig(box_margin=0.01), narrow)
    loop = _loop(panda, LoopConfig(halt_disables=True), bounds)
    r = Robot(loop)
    assert loop.on_goal(np.array([0.5, 0.3, 0.45]), "world") == ""  # inside the goal box
    before = []
    for _ in range(150):
        tks = r.run(1)
        if loop.status == lp.HALTED_LIMIT:
            break
        before += tks
    assert loop.status == lp.HALTED_LIMIT and "motion bounds" in loop.reason, loop.reason
    assert "outside the workspace box" in loop.reason and not loop.enabled
    # the knot that would have crossed lay beyond those already sent (the committed ones)
    D = loop.planner.cfg.commit_periods
    assert int(re.search(r"knot (\d+)", loop.reason).group(1)) >= D, loop.reason
    assert before and all(bounds.check(tk.trajectory.positions) == "" for tk in before)
    tray_y = [panda.tray_state(q, np.zeros(7), np.zeros(7))["p"][1] for tk in before
              for q in tk.trajectory.positions]
    assert max(tray_y) <= 0.1 + 0.01 + 1e-6
    stop = r.run(40)
    assert not any(tk.stepped for tk in stop) and loop.planner.at_rest
    assert loop.stats.bounds_halts == 1
    # before the halt, steps whose planned knots alone crossed went out without them (no halt yet)
    # (measured: 4, each within the bounds like every message before the halt, asserted above)
    assert loop.stats.bounds_trims >= 1
    final = panda.tray_state(loop.planner.knot(10**6)[0], np.zeros(7), np.zeros(7))["p"]
    assert final[1] <= 0.1 + 0.01 + 0.005  # the stop after the committed knots ends within 5 mm of the bound

    # the table: 2 cm clearance above a plane that the hand's spheres reach on the way down
    table = _bounds(panda, MotionBoundsConfig(table_height=0.25, table_clearance=0.02))
    assert table.check(np.array([panda.config.home_q("center")])) == ""
    loop = _loop(panda, LoopConfig(), table)
    r = Robot(loop)
    assert loop.on_goal(np.array([0.5, 0.0, 0.31]), "world") == ""
    before = []
    for _ in range(150):
        tks = r.run(1)
        if loop.status == lp.HALTED_LIMIT:
            break
        before += tks
    assert loop.status == lp.HALTED_LIMIT and "too near the table" in loop.reason, loop.reason
    assert loop.enabled  # halt_disables false: a new goal resumes
    assert int(re.search(r"knot (\d+)", loop.reason).group(1)) >= D, loop.reason
    assert before and all(table.check(tk.trajectory.positions) == "" for tk in before)
    # a goal that keeps the bounds resumes and is reached without another halt: straight up from the
    # halt (this MPC does not price the table, so a goal to the side may dip a plan into it: at the
    # 2.5 m/s^2 approach of session 12, [0.5, 0.1, 0.5] did, halting again)
    r.run(40)
    assert loop.on_goal(np.array([0.5, 0.0, 0.5]), "world") == ""
    r.run(200)
    assert loop.status == lp.REACHED and loop.stats.bounds_halts == 1, loop.reason
