"""The goal cost's approach profile: its reference speed and velocity in closed form, and the
pseudo-Huber pricing of the error (quadratic for small errors, linear for large ones)."""

from __future__ import annotations

import math

import torch

from cvmpc_ros.control.costs.goal import GoalCost, GoalCostConfig
from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.robot.kinematics import TrayState

CFG = GoalCostConfig(weight=0.0, approach_weight=1.0, approach_acceleration=1.5, approach_speed=0.7,
                     approach_time_constant=0.15, approach_radius=0.5, approach_huber=0.15)


def test_reference_speed_is_cap_then_constant_deceleration_then_first_order() -> None:
    cost = GoalCost(CFG)
    a, vmax, tau = 1.5, 0.7, 0.15
    d_lin = 2.0 * a * tau**2  # sqrt(2 a d) = d / tau here: 6.75 cm
    d_cap = vmax**2 / (2.0 * a)  # sqrt(2 a d) = vmax here: 16.3 cm
    for d, want in ((0.0, 0.0), (0.01, 0.01 / tau), (d_lin, d_lin / tau), (0.1, math.sqrt(2 * a * 0.1)),
                    (d_cap, vmax), (0.5, vmax)):
        got = float(cost.reference_speed(torch.tensor(d, dtype=torch.float64)))
        assert abs(got - want) < 1e-12, (d, got, want)
    assert abs(d_lin / tau - math.sqrt(2 * a * d_lin)) < 1e-12  # continuous where the parts meet
    # the velocity points at the goal with that speed
    p = torch.tensor([[0.3, 0.1, 0.5]], dtype=torch.float64)
    goal = torch.tensor([0.6, -0.3, 0.5], dtype=torch.float64)
    d = torch.linalg.vector_norm(p - goal, dim=-1)
    v = cost.reference_velocity(goal - p, d)
    assert torch.allclose(torch.linalg.vector_norm(v, dim=-1), torch.tensor([vmax], dtype=torch.float64))
    assert torch.allclose(v / vmax, (goal - p) / d.unsqueeze(-1))


def _traj(v: torch.Tensor, w: torch.Tensor, p: torch.Tensor, goal: torch.Tensor) -> RolloutTrajectory:
    n, h = v.shape[:2]
    eye = torch.eye(3, dtype=v.dtype).expand(n, h, 3, 3)
    z = torch.zeros_like(v)
    tray = TrayState(p=p, R=eye, v=v, w=w, a=z, alpha=z)
    zq = torch.zeros(n, h, 7, dtype=v.dtype)
    t = torch.full((h,), 0.02, dtype=v.dtype)
    return RolloutTrajectory(q=zq, dq=zq, ddq=zq, tray=tray, dt=t, t=torch.cumsum(t, 0), goal=goal)


def test_approach_error_is_priced_quadratic_when_small_and_linear_when_large() -> None:
    cost = GoalCost(CFG)
    goal = torch.tensor([1.0, 0.0, 0.5], dtype=torch.float64)
    p = torch.tensor([0.0, 0.0, 0.5], dtype=torch.float64).expand(1, 1, 3)  # 1 m away: v_ref = 0.7 m/s along x
    delta = CFG.approach_huber
    for err in (1e-3, 0.01, 0.5, 5.0):
        v = torch.tensor([[[0.7 - err, 0.0, 0.0]]], dtype=torch.float64)  # slower than the reference by err
        c = float(cost(_traj(v, torch.zeros_like(v), p, goal))[0, 0])
        want = 2 * delta**2 * (math.sqrt(1 + err**2 / delta**2) - 1)
        assert abs(c - want) < 1e-8 * max(err, want), (err, c, want)  # (v_ref is off by d * 1e-9: d + 1e-9)
        if err <= 0.01:
            assert abs(c - err**2) < 0.01 * err**2  # quadratic regime
        if err >= 5.0:
            assert abs(c - 2 * delta * err) < 0.05 * c  # linear regime
    # the angular rate counts as the speed rho * ||w||
    v = torch.tensor([[[0.7, 0.0, 0.0]]], dtype=torch.float64)
    w = torch.tensor([[[0.0, 0.0, 0.02]]], dtype=torch.float64)
    c = float(cost(_traj(v, w, p, goal))[0, 0])
    e2 = (CFG.approach_radius * 0.02) ** 2
    assert abs(c - 2 * delta**2 * (math.sqrt(1 + e2 / delta**2) - 1)) < 1e-15


def test_orientation_tilt_limit_prices_only_the_tilt_beyond_it() -> None:
    """OrientationCost's limit: limit_weight * (tilt - tilt_limit)^2 [deg^2] beyond the limit and 0
    up to it (closed form for trays tilted 0..25 deg about x), added to the weight's (1 - cos tilt);
    its gradient is finite at a level tray (the acos is taken of min(cos tilt, cos limit)); a term
    without limit_weight is the plain level cost."""
    from cvmpc_ros.control.costs.tray_motion import OrientationCost, OrientationCostConfig

    tilts = torch.tensor([0.0, 5.0, 14.0, 16.0, 20.0, 25.0], dtype=torch.float64, requires_grad=True)
    th = torch.deg2rad(tilts)
    c, s = torch.cos(th), torch.sin(th)
    one, zero = torch.ones_like(c), torch.zeros_like(c)
    R = torch.stack([torch.stack([one, zero, zero], -1), torch.stack([zero, c, -s], -1),
                     torch.stack([zero, s, c], -1)], -2).unsqueeze(0)  # (1, 6, 3, 3) about x
    v = torch.zeros(1, 6, 3, dtype=torch.float64)
    traj = _traj(v, v, v, torch.zeros(3, dtype=torch.float64))
    traj = RolloutTrajectory(q=traj.q, dq=traj.dq, ddq=traj.ddq, dt=traj.dt, t=traj.t, goal=traj.goal,
                             tray=TrayState(p=v, R=R, v=v, w=v, a=v, alpha=v), jacobian=None)
    got = OrientationCost(OrientationCostConfig(weight=2.0, limit_weight=3.0, tilt_limit=14.0))(traj)[0]
    want = 2.0 * (1.0 - c) + 3.0 * torch.clamp(tilts - 14.0, min=0.0) ** 2
    assert torch.allclose(got, want, atol=1e-9)
    got.sum().backward()
    assert tilts.grad is not None and bool(torch.isfinite(tilts.grad).all())
    plain = OrientationCost(OrientationCostConfig(weight=2.0))(traj)[0]
    assert torch.allclose(plain, 2.0 * (1.0 - c))
