"""The approach guide: one particle that follows the goal cost's approach profile on a level tray.

Near the goal the sampling optimizer is slow to close the last centimetres: its samples are
Gaussian in joint space around a mean that has slowed early, and the tray arrives leaning by a
few degrees that it then re-levels slowly (docs/agile-motion.md, session 8). This guide is the
motion the cost asks for, proposed in place of the longest stop among the guide particles
(``mppi.guide_particles``; off in every shipped controller, docs/agile-motion.md session 8 says
why): within ``radius`` of the goal, the tray twist xi = [v; w] moves from its current value towards

    v_ref = (goal - p) / d * min(approach_speed, sqrt(2 a d), d / tau)   (the goal cost's profile),
    w_ref = (n x z) / level_time_constant                                (turning the normal n up),

at most ``acceleration`` [m/s^2] (angular: ``acceleration`` / rho) per second, integrated along the
horizon from the start's tray state (a straight-line prediction of p and n); the joint velocities
are the rho-weighted, damped pseudo-inverse of the start's tray Jacobian applied to that twist,
plus the start's self-motion decaying with ``self_motion_time_constant``; each knot acceleration
is the slope from the rollout's velocity at the knot to the next target (the rollout integrates
linear ramps between knots, so the guide's velocity lags the targets by about a step, without the
knot-rate ringing of an exact inverse), clamped to the action bounds. The Jacobian is the
start's for the whole horizon, which is why the guide is only proposed near the goal: there the
motion is short and the pose changes little. Far from it, the optimizer's own samples decide (a
min-norm joint motion over a long move can lead the arm into its joint limits). Like every
particle, the guide wins only where the cost prefers it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from cvmpc_ros.control.costs.goal import GoalCost
from cvmpc_ros.yamlio import ranged

#: (q, dq, ddq), each (nq,) -> the tray state of one configuration: p, v, w (3,), R (3, 3), J (6, nq)
#: [linear; angular], world-aligned (e.g. :meth:`~cvmpc_ros.robot.model.RobotModel.tray_state`)
TrayStateFn = Callable[[np.ndarray, np.ndarray, np.ndarray], dict[str, np.ndarray]]


@dataclass(frozen=True)
class ApproachGuideConfig:
    """Section ``approach_guide`` of a controller file (present: on)."""

    radius: float = ranged(0.15, gt=0.0, le=1.0)  #: [m] proposed while the tray is this close to the goal
    acceleration: float = ranged(1.5, gt=0.0, le=10.0)  #: [m/s^2] rate of change of the guide's tray velocity
    level_time_constant: float = ranged(0.2, gt=0.0, le=5.0)  #: [s] tau of the re-levelling rate
    self_motion_time_constant: float = ranged(0.2, gt=0.0, le=5.0)  #: [s] decay of the start's self-motion


class ApproachGuide:
    """Proposes the approach particle (module docstring).

    Args:
        cfg: the section ``approach_guide``.
        goal: the controller's goal cost (its approach profile, :meth:`GoalCost.speed_at`).
        tray_state: the start's tray state and Jacobian (:data:`TrayStateFn`; Pinocchio's, for one
            state much cheaper than the batched recursion).
        dts: (H,) [s] the rollout's step lengths.
        action_bounds: (lo, hi), each (nq,) [rad/s^2] the rollout's action bounds.
        radius_rho: [m] rho weighting angular against linear motion (``rollout.basis_radius``).
        damping: [m] damping of the pseudo-inverse (``rollout.basis_damping``).
    """

    def __init__(self, cfg: ApproachGuideConfig, goal: GoalCost, tray_state: TrayStateFn,
                 dts: torch.Tensor, action_bounds: tuple[torch.Tensor, torch.Tensor],
                 radius_rho: float, damping: float):
        self.cfg = cfg
        self.goal = goal
        self.tray_state = tray_state
        self.dts = dts.detach().cpu().numpy().astype(np.float64)  # (H,) [s]
        self.t = np.cumsum(self.dts)  # (H,) [s] the knots' times
        self.lo = action_bounds[0].detach().cpu().numpy().astype(np.float64)
        self.hi = action_bounds[1].detach().cpu().numpy().astype(np.float64)
        self.w = np.array([1.0, 1.0, 1.0, radius_rho, radius_rho, radius_rho])  # (6,) W
        self.damp = damping**2 * np.eye(6)
        self.rate_lin = cfg.acceleration * self.dts  # (H,) [m/s] per step
        self.rate_ang = cfg.acceleration / radius_rho * self.dts  # (H,) [rad/s] per step
        self.null_decay = np.exp(-self.t / cfg.self_motion_time_constant)  # (H,)
        self._dtype, self._device = dts.dtype, dts.device

    def __call__(self, q: torch.Tensor, dq: torch.Tensor, ddq: torch.Tensor | None, goal: torch.Tensor
                 ) -> torch.Tensor | None:
        """(1, H, nq) [rad/s^2] the guide from the start (q, dq, ddq) (nq,) towards ``goal`` (3,)
        [m], or None when the tray is farther than ``radius`` from it."""
        q0 = q.detach().cpu().numpy().astype(np.float64)
        dq0 = dq.detach().cpu().numpy().astype(np.float64)
        a_prev = np.zeros_like(dq0) if ddq is None else ddq.detach().cpu().numpy().astype(np.float64)
        tray = self.tray_state(q0, dq0, a_prev)
        p = np.array(tray["p"], dtype=np.float64)
        g = goal.detach().cpu().numpy().astype(np.float64)
        if float(np.linalg.norm(g - p)) > self.cfg.radius:
            return None
        J = np.asarray(tray["J"], dtype=np.float64)  # (6, nq)
        n = np.array(tray["R"], dtype=np.float64)[:, 2]
        xi = np.concatenate([tray["v"], tray["w"]]).astype(np.float64)
        jw = J * self.w[:, None]
        pinv = jw.T @ np.linalg.inv(jw @ jw.T + self.damp)  # (nq, 6)
        null0 = dq0 - pinv @ (jw @ dq0)  # the start's self-motion
        tau_l = self.cfg.level_time_constant
        H = self.dts.shape[0]
        acts = np.empty((H, dq0.shape[0]))
        v_prev = dq0
        for h in range(H):
            to = g - p
            d = float(np.linalg.norm(to))
            v_ref = to * (self.goal.speed_at(d) / (d + 1e-9))
            w_ref = np.array([n[1], -n[0], 0.0]) / tau_l  # n x z
            dv, dw = v_ref - xi[:3], w_ref - xi[3:]
            xi[:3] += dv * min(1.0, self.rate_lin[h] / (math.sqrt(dv @ dv) + 1e-12))
            xi[3:] += dw * min(1.0, self.rate_ang[h] / (math.sqrt(dw @ dw) + 1e-12))
            dt = self.dts[h]
            p = p + xi[:3] * dt
            w = xi[3:]
            n = n + dt * np.array([w[1] * n[2] - w[2] * n[1], w[2] * n[0] - w[0] * n[2], w[0] * n[1] - w[1] * n[0]])
            n /= math.sqrt(n @ n)
            dq_target = pinv @ (self.w * xi) + null0 * self.null_decay[h]
            # the knot acceleration of the step's mean slope to dq_target (the exact trapezoid inverse,
            # 2 (dq_target - dq) / dt - a_prev, rings at the knot rate from any start acceleration;
            # this one lags by about a step and any error decays by half per step)
            a = np.clip((dq_target - v_prev) / dt, self.lo, self.hi)
            v_prev = v_prev + dt * (a_prev + a) / 2.0
            a_prev = a
            acts[h] = a
        return torch.as_tensor(acts, dtype=self._dtype, device=self._device).unsqueeze(0)
