"""The approach guide (cvmpc_ros/control/approach_guide.py): the particle that follows the goal
cost's approach profile on a level tray near the goal, checked through the rollout's own
integration and the batched kinematics."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cvmpc_ros.control.factory import make_controller
from cvmpc_ros.control.rollout import RolloutState
from cvmpc_ros.control.spec import load_controller_spec
from cvmpc_ros.errors import ConfigError


def _guided(tmp_path, panda, base="mpc-friction"):  # type: ignore[no-untyped-def]
    """A shipped controller with the approach guide's radius and acceleration given (the values of
    _base.yaml, where it is on for every shipped controller)."""
    f = tmp_path / f"{base}-guided.yaml"
    f.write_text(f"base: {base}\napproach_guide: {{radius: 0.15, acceleration: 1.5}}\n")
    return make_controller(str(f), "cube", panda=panda, dtype=torch.float64)


def _yaml(tmp_path, body, base="mpc-friction"):  # type: ignore[no-untyped-def]
    f = tmp_path / "variant.yaml"
    f.write_text(f"base: {base}\n{body}\n")
    return f


def _start(panda, ctrl, dq=None):  # type: ignore[no-untyped-def]
    q0 = torch.tensor(panda.config.home_q("center"))
    dq0 = torch.zeros(7, dtype=torch.float64) if dq is None else dq
    tray = ctrl.kin(q0, dq0, torch.zeros(7, dtype=torch.float64))
    return q0, dq0, tray


def _tray_along(ctrl, q0, dq0, acts):  # type: ignore[no-untyped-def]
    """The tray states (H,) of the rollout of one (1, H, nq) action sequence."""
    q, dq = ctrl.rollout.integrate(q0, dq0, acts)
    return ctrl.kin(q[0], dq[0], acts[0])


def test_guide_follows_the_profile_towards_the_goal_within_its_acceleration(panda, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """From rest 0.12 m from the goal (inside the 0.15 m radius): the guide's tray velocity points at
    the goal, grows by about ``acceleration`` x t (the start's Jacobian is near exact at the first knots),
    never exceeds the profile's speed at the start's distance, and the tray ends nearer the goal."""
    ctrl = _guided(tmp_path, panda)
    guide = ctrl.rollout.approach_guide
    assert guide is not None and guide.cfg.radius == 0.15 and guide.cfg.acceleration == 1.5
    q0, dq0, tray0 = _start(panda, ctrl)
    offset = torch.tensor([0.06, -0.08, -0.06], dtype=torch.float64)  # 0.117 m
    goal = tray0.p + offset
    acts = guide(q0, dq0, None, goal)
    assert acts is not None and acts.shape == (1, ctrl.rollout.horizon, 7)
    tray = _tray_along(ctrl, q0, dq0, acts)
    u = (offset / offset.norm()).numpy()
    t = ctrl.rollout.t.numpy()
    v = tray.v.numpy()
    speed = np.linalg.norm(v, axis=1)
    for h in range(2, 9):  # (the guide's velocity lags its targets by about a step)
        assert float(v[h] @ u) / speed[h] > 0.99, h  # towards the goal
        assert speed[h] == pytest.approx(1.5 * t[h], rel=0.1), h
    assert speed.max() <= guide.goal.speed_at(float(offset.norm())) * 1.05
    d = np.linalg.norm(goal.numpy() - tray.p.numpy(), axis=1)
    assert d[-1] < 0.3 * float(offset.norm())


def test_guide_levels_a_tilted_tray_and_ends_the_self_motion(panda, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """At the goal with the tray tilted (the start rotated about a wrist joint), the guide turns the
    normal up: the tilt falls along the rollout; and a start moving only in the arm's self-motion
    (null space of the tray Jacobian) slows as exp(-t / self_motion_time_constant)."""
    ctrl = _guided(tmp_path, panda)
    guide = ctrl.rollout.approach_guide
    assert guide is not None
    q0 = torch.tensor(panda.config.home_q("center"))
    q0[5] += 0.12  # tilts the tray
    zero = torch.zeros(7, dtype=torch.float64)
    tray0 = ctrl.kin(q0, zero, zero)
    tilt0 = 1.0 - float(tray0.R[2, 2])
    assert tilt0 > 1e-3
    acts = guide(q0, zero, None, tray0.p.clone())
    assert acts is not None
    tray = _tray_along(ctrl, q0, zero, acts)
    tilt = 1.0 - tray.R[:, 2, 2].numpy()
    assert tilt[-1] < 0.2 * tilt0 and np.all(np.diff(tilt[:8]) < 0.0)
    # pure self-motion at the start (level tray, at the goal)
    q0 = torch.tensor(panda.config.home_q("center"))
    tray0 = ctrl.kin(q0, zero, zero)
    _, jac = ctrl.kin.forward_with_jacobian(q0, zero, zero)
    null = torch.linalg.svd(jac, full_matrices=True).Vh[-1]
    dq0 = 0.3 * null / null.abs().max()
    acts = guide(q0, dq0, None, tray0.p.clone())
    assert acts is not None
    _, dq = ctrl.rollout.integrate(q0, dq0, acts)
    speed = dq[0].norm(dim=-1).numpy() / float(dq0.norm())
    decay = np.exp(-ctrl.rollout.t.numpy() / guide.cfg.self_motion_time_constant)
    assert np.all(np.diff(speed[:12]) < 0.0)
    for h in range(2, 10):  # between the targets' decay and that of two steps before (the lag)
        assert 0.9 * decay[h] <= speed[h] <= 1.1 * decay[h - 2], h


def test_guide_is_proposed_only_within_its_radius_in_place_of_the_longest_stop(panda, tmp_path) -> None:  # type: ignore[no-untyped-def]
    ctrl = _guided(tmp_path, panda)
    ro = ctrl.rollout
    q0, dq0, tray0 = _start(panda, ctrl, dq=torch.linspace(-0.1, 0.1, 7, dtype=torch.float64))
    far = RolloutState(q=q0, dq=dq0, goal=tray0.p + torch.tensor([0.0, 0.0, -0.2], dtype=torch.float64))
    assert ro.approach_guide is not None and ro.approach_guide(q0, dq0, None, far.goal) is None
    assert torch.equal(ro.guide_actions(far, 4), ro.stop_actions(far, 4))
    near = RolloutState(q=q0, dq=dq0, goal=tray0.p + torch.tensor([0.0, 0.1, 0.0], dtype=torch.float64))
    g = ro.guide_actions(near, 4)
    assert g.shape == (4, ro.horizon, 7)
    assert torch.equal(g[:3], ro.stop_actions(near, 3))
    assert torch.equal(g[3:], ro.approach_guide(q0, dq0, None, near.goal))  # type: ignore[arg-type]
    lo, hi = ro.action_bounds
    assert bool(((g >= lo) & (g <= hi)).all())


def test_speed_at_is_the_reference_speed(panda, tmp_path) -> None:  # type: ignore[no-untyped-def]
    guide = _guided(tmp_path, panda, "mpc-goal").rollout.approach_guide
    assert guide is not None
    goal = guide.goal
    d = np.linspace(0.0, 0.6, 61)
    ref = goal.reference_speed(torch.tensor(d)).numpy()
    assert np.allclose([goal.speed_at(float(x)) for x in d], ref, rtol=1e-12, atol=1e-15)


def test_approach_guide_section_is_checked(tmp_path) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "g.yaml"
    f.write_text("base: mpc-goal\napproach_guide: {radius: 0}\n")
    with pytest.raises(ConfigError, match=r"approach_guide\.radius.*g\.yaml"):
        load_controller_spec(f)
    f.write_text("base: mpc-goal\nmppi: {guide_particles: 0}\napproach_guide: {}\n")
    with pytest.raises(ConfigError, match=r"approach_guide.*mppi\.guide_particles.*g\.yaml"):
        load_controller_spec(f)
    with pytest.raises(ConfigError, match=r"mppi\.guide_particles"):  # _base.yaml turns it on
        load_controller_spec(_yaml(tmp_path, "mppi: {guide_particles: 0}", "mpc-goal"))
    f.write_text("base: mpc-goal\nmppi: {guide_particles: 0}\napproach_guide: {enabled: false}\n")
    spec = load_controller_spec(f)
    assert spec.approach_guide is None and spec.mppi.guide_particles == 0


def test_guide_is_dropped_where_its_rollout_nears_a_joint_limit(panda, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The elbow (joint 4) 0.25 rad from its upper limit (the arm near stretched) and the goal 0.12 m
    further out: the guide unfolds the elbow, so it is dropped at the default 0.2 rad margin and
    proposed at margin 0 (where its knots still stay on the limit's side)."""
    ctrl = _guided(tmp_path, panda)
    guide = ctrl.rollout.approach_guide
    assert guide is not None and guide.cfg.joint_margin == 0.2
    q0 = torch.tensor(panda.config.home_q("center"))
    q0[3] = float(panda.q_upper[3]) - 0.25
    zero = torch.zeros(7, dtype=torch.float64)
    tray0 = ctrl.kin(q0, zero, zero)
    out = tray0.p * torch.tensor([1.0, 1.0, 0.0], dtype=torch.float64)
    goal = tray0.p + 0.12 * out / out.norm()
    before = dict(guide.counts)
    assert guide(q0, zero, None, goal) is None
    assert guide.counts["joints"] == before["joints"] + 1
    loose = make_controller(str(_yaml(tmp_path, "approach_guide: {joint_margin: 0.0}")), "cube", panda=panda,
                            dtype=torch.float64).rollout.approach_guide
    assert loose is not None
    acts = loose(q0, zero, None, goal)
    assert acts is not None and loose.counts["proposed"] == 1
    q, _ = ctrl.rollout.integrate(q0, zero, acts)
    assert float(q[0, :, 3].max()) > float(q0[3]) + 0.05 and float(q[0, :, 3].max()) <= float(panda.q_upper[3])


def test_guide_is_dropped_where_it_nears_the_motion_bounds_or_makes_no_progress(panda, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Given the planner's motion bounds (a table 1 cm below the clearance of the lowest sphere of the
    hand and tray at the start), a goal 0.1 m straight down is dropped for 'bounds', proposed
    without them; a start moving away from the goal at 0.8 m/s cannot come back nearer within the
    horizon at 1.5 m/s^2: dropped for 'progress'."""
    from cvmpc_ros.control.motion_bounds import MotionBounds, MotionBoundsConfig
    from cvmpc_ros.control.workspace import load_workspace
    from cvmpc_ros.robot.collision_spheres import load_spheres

    ctrl = _guided(tmp_path, panda)
    guide = ctrl.rollout.approach_guide
    assert guide is not None
    q0, zero, tray0 = _start(panda, ctrl)
    goal = tray0.p - torch.tensor([0.0, 0.0, 0.1], dtype=torch.float64)
    probe = MotionBounds(MotionBoundsConfig(table_height=-1.0), panda, load_spheres(), load_workspace())
    low = probe.kin.centers_numpy(q0.numpy()[None])[0, :-1, 2] - probe._radii  # each sphere's lowest point
    hand = [i for i, sp in enumerate(probe.kin.spheres[: probe.n_spheres]) if sp.frame in ("hand", "tray")]
    lowest = float(low[hand].min())
    bounds = MotionBounds(MotionBoundsConfig(table_height=lowest - 0.02 - 0.01), panda, load_spheres(),
                          load_workspace())
    assert bounds.check(q0.numpy()[None]) == ""
    assert guide(q0, zero, None, goal) is not None  # no bounds given
    ctrl.planner(bounds)  # the planner hands its bounds to the guide
    assert guide.bounds is bounds
    n = guide.counts["bounds"]
    assert guide(q0, zero, None, goal) is None and guide.counts["bounds"] == n + 1
    ctrl.planner(None)
    assert guide.bounds is None
    # moving away fast
    _, jac = ctrl.kin.forward_with_jacobian(q0, zero, zero)
    away = torch.tensor([0.0, -0.8, 0.0], dtype=torch.float64)
    dq0 = torch.linalg.pinv(jac[:3]) @ away
    goal = tray0.p + torch.tensor([0.0, 0.1, 0.0], dtype=torch.float64)
    n = guide.counts["progress"]
    assert guide(q0, dq0, None, goal) is None and guide.counts["progress"] == n + 1
