"""Tray goal position (STORM's L2 goal cost) and a level tray near the goal."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import torch

from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.control.vector_ops import norm
from cvmpc_ros.yamlio import ranged


@dataclass(frozen=True)
class GoalCostConfig:
    weight: float = ranged(100.0, ge=0.0)  #: [1/m] on ||p - goal||
    terminal_weight: float = ranged(0.0, ge=0.0)  #: [1/m] extra weight on the last step's distance
    level_weight: float = ranged(0.0, ge=0.0)  #: [-] on (1 - cos tilt) within ``level_radius`` of the goal
    level_radius: float = ranged(0.1, gt=0.0)  #: [m] (> 0: the ramp divides by it)
    rest_weight: float = ranged(0.0, ge=0.0)  #: [s/m] on ||[v; w]|| within ``level_radius`` of the goal
    approach_weight: float = ranged(0.0, ge=0.0)  #: [s^2/m^2] on huber(||v - v_ref(p)||^2 + rho^2 ||w||^2)
    approach_acceleration: float = ranged(1.5, gt=0.0, le=20.0)  #: [m/s^2] deceleration a of sqrt(2 a d)
    approach_speed: float = ranged(0.8, gt=0.0, le=2.0)  #: [m/s] cruise speed: the profile's cap
    approach_time_constant: float = ranged(0.15, gt=0.0, le=5.0)  #: [s] tau of the final d / tau (it divides)
    approach_radius: float = ranged(0.5, ge=0.0, le=1.0)  #: [m] rho: angular rate w counts as speed rho ||w||
    #: [m/s] delta: the approach error e is priced 2 delta^2 (sqrt(1 + e^2 / delta^2) - 1), about e^2 below
    #: delta and 2 delta e above, so a reference far from the current speed (the start of a long move) pulls
    #: no harder than that against the stability terms
    approach_huber: float = ranged(0.15, gt=0.0, le=10.0)


class GoalCost:
    """weight * ||p_h - goal|| (+ terminal_weight at h = H-1); near the goal also a level tray
    (level_weight * (1 - cos tilt)) at rest (rest_weight * ||[v; w]||), both ramped in linearly
    from ``level_radius`` to the goal.

    The approach term, approach_weight * huber(||v_h - v_ref(p_h)||^2 + rho^2 ||w_h||^2) (quadratic
    below ``approach_huber``, linear above), asks for one smooth motion into the goal: v_ref points
    at the goal with the speed min(approach_speed, sqrt(2 a d), d / tau) at distance d — cruise, a
    constant deceleration a that ends at rest on the goal, and for the last 2 a tau^2 a first-order
    settle (time constant tau), so that the speed goes to zero smoothly instead of with the sqrt's
    infinite slope. A pure distance cost has the same pull at every distance and needs the rest
    term to stop, which also brakes the approach far from the goal; this reference says how fast
    to be at every distance. With it on, the rest term measures the twist relative to the
    reference, [v - v_ref; w]: the same at the goal (v_ref = 0 there), but no brake on an approach
    that follows the profile. The angular part (rho) keeps the tray from spinning about the
    vertical on the way, which nothing else prices and which the at-rest test counts.
    """

    name: ClassVar[str] = "goal"
    needs_jacobian: ClassVar[bool] = False

    def __init__(self, cfg: GoalCostConfig):
        self.cfg = cfg
        self._terminal = float(cfg.terminal_weight)
        self._approach = float(cfg.approach_weight) > 0.0  # decided here: no branch per call on weights
        self._rho2 = float(cfg.approach_radius) ** 2
        self._delta2 = float(cfg.approach_huber) ** 2  # pseudo-Huber 2 delta^2 (sqrt(1 + e^2 / delta^2) - 1)

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        cfg = self.cfg
        tray = traj.tray
        to_goal = traj.goal - tray.p  # (N, H, 3) [m]
        d = norm(to_goal)  # (N, H) [m]
        c = cfg.weight * d
        c[:, -1] = c[:, -1] + self._terminal * d[:, -1]
        near = torch.clamp(1.0 - d / cfg.level_radius, min=0.0)
        tilt = 1.0 - tray.R[..., 2, 2]
        w2 = tray.w.square().sum(-1)
        if self._approach:
            dv2 = (tray.v - self.reference_velocity(to_goal, d)).square().sum(-1)
            e2 = dv2 + self._rho2 * w2
            c = c + (2.0 * cfg.approach_weight * self._delta2) * (torch.sqrt(1.0 + e2 / self._delta2) - 1.0)
        else:
            dv2 = tray.v.square().sum(-1)
        twist = torch.sqrt(dv2 + w2 + 1e-12)
        return c + near * (cfg.level_weight * tilt + cfg.rest_weight * twist)

    def reference_speed(self, d: torch.Tensor) -> torch.Tensor:
        """(...,) [m/s] the approach profile's speed at distances ``d`` (...,) [m] from the goal."""
        cfg = self.cfg
        s = torch.minimum(torch.sqrt(2.0 * cfg.approach_acceleration * d), d / cfg.approach_time_constant)
        return torch.clamp(s, max=cfg.approach_speed)

    def speed_at(self, d: float) -> float:
        """[m/s] :meth:`reference_speed` of one distance ``d`` [m], in plain floats (the approach guide's
        per-step prediction; the same formula)."""
        cfg = self.cfg
        return min(math.sqrt(2.0 * cfg.approach_acceleration * d), d / cfg.approach_time_constant, cfg.approach_speed)

    def reference_velocity(self, to_goal: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        """(..., 3) [m/s] along ``to_goal`` (..., 3) [m] (goal - p, the offset the distance cost
        already has) at :meth:`reference_speed` of its norm ``d`` (...,) [m]."""
        return to_goal * (self.reference_speed(d) / (d + 1e-9)).unsqueeze(-1)
