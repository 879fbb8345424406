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
