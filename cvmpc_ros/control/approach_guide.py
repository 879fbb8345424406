"""The approach guide: one particle that follows the goal cost's approach profile on a level tray.

Near the goal the sampling optimizer is slow to close the last centimetres: its samples are
Gaussian in joint space around a mean that has slowed early, and the tray arrives leaning by a
few degrees that it then re-levels slowly (docs/agile-motion.md, session 8). This guide is the
motion the cost asks for, proposed in place of the longest stop among the guide particles
(``mppi.guide_particles``; on in every shipped controller through ``_base.yaml``, made safe in
session 9 by the checks below): within ``radius`` of the goal, the tray twist xi = [v; w] moves
from its current value towards

    v_ref = (goal - p) / d * min(approach_speed, sqrt(2 a d), d / tau)   (the goal cost's profile),
    w_ref = (n x z) / level_time_constant                                (turning the normal n up),

at most ``acceleration`` [m/s^2] (angular: ``acceleration`` / rho) per second from the start's tray
twist. It is a resolved-rate loop closed along the horizon: at every knot p, n and the tray
Jacobian J are those of the knot's configuration (Pinocchio, a few microseconds each), the joint
velocity target is the rho-weighted, damped pseudo-inverse of J applied to the twist plus the
knot's self-motion (null space of J) decaying with ``self_motion_time_constant``, and the knot
acceleration is the slope from the rollout's velocity at the knot to that target (the rollout
integrates linear ramps between knots, so the guide's velocity lags its targets by about a step,
without the knot-rate ringing of an exact inverse), clamped to the action bounds; the knots are
integrated exactly as the rollout integrates them.

It is not proposed (the longest stop keeps its place) where its own rollout

* ends no nearer the goal than it starts (a pose at the edge of reach where the min-norm motion
  does not close the distance),
* brings a joint nearer than ``joint_margin`` to a position limit (nearer than at the start, where
  it starts nearer): the elbow folded at the edge of reach is where the session-8 guide led
  CV-MPC into goal sequences it never finished (docs/agile-motion.md),
* or, given the planner's motion bounds (:meth:`keep_within`), leaves them (goes further out than
  the start, where it starts outside): they are checked on every sent knot, and a guide that the
  cost preferred near the table led to a halt.

Far from the goal it is not proposed either: there the optimizer's own samples decide (a min-norm
joint motion over a long move can lead the arm into its joint limits). Like every particle, the
guide wins only where the cost prefers it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from cvmpc_ros.control.costs.goal import GoalCost
from cvmpc_ros.control.motion_bounds import MotionBounds
from cvmpc_ros.yamlio import ranged

#: q (nq,) -> the tray pose and Jacobian of one configuration: p (3,), R (3, 3), J (6, nq) [linear;
#: angular], world-aligned (:meth:`~cvmpc_ros.robot.model.RobotModel.tray_pose_jacobian`)
PoseJacobianFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class ApproachGuideConfig:
    """Section ``approach_guide`` of a controller file (present: on)."""

    radius: float = ranged(0.15, gt=0.0, le=1.0)  #: [m] proposed while the tray is this close to the goal
    acceleration: float = ranged(1.5, gt=0.0, le=10.0)  #: [m/s^2] rate of change of the guide's tray velocity
    level_time_constant: float = ranged(0.2, gt=0.0, le=5.0)  #: [s] tau of the re-levelling rate
    self_motion_time_constant: float = ranged(0.2, gt=0.0, le=5.0)  #: [s] decay of the self-motion
    #: [rad] not proposed where its rollout brings a joint nearer than this to a position limit
    joint_margin: float = ranged(0.2, ge=0.0, le=1.0)


#: why a guide was not proposed (the keys of :attr:`ApproachGuide.counts`, with 'proposed' and 'far')
DROPS = ("progress", "joints", "bounds")


class ApproachGuide:
    """Proposes the approach particle (module docstring).

    Args:
        cfg: the section ``approach_guide``.
        goal: the controller's goal cost (its approach profile, :meth:`GoalCost.speed_at`).
        pose_jacobian: q (nq,) -> the tray's p (3,) [m], R (3, 3), J (6, nq) [linear; angular],
            world-aligned (:meth:`~cvmpc_ros.robot.model.RobotModel.tray_pose_jacobian`).
        dts: (H,) [s] the rollout's step lengths.
        action_bounds: (lo, hi), each (nq,) [rad/s^2] the rollout's action bounds.
        q_limits: (lower, upper), each (nq,) [rad] the joint position limits.
        radius_rho: [m] rho weighting angular against linear motion (``rollout.basis_radius``).
        damping: [m] damping of the pseudo-inverse (``rollout.basis_damping``).

    Attributes:
        counts: how often it was proposed, too far, or dropped for each reason of :data:`DROPS`.
    """

    def __init__(self, cfg: ApproachGuideConfig, goal: GoalCost, pose_jacobian: PoseJacobianFn,
                 dts: torch.Tensor, action_bounds: tuple[torch.Tensor, torch.Tensor],
                 q_limits: tuple[np.ndarray, np.ndarray], radius_rho: float, damping: float):
        self.cfg = cfg
        self.goal = goal
        self.pose_jacobian = pose_jacobian
        self.dts = dts.detach().cpu().numpy().astype(np.float64)  # (H,) [s]
        self.lo = action_bounds[0].detach().cpu().numpy().astype(np.float64)
        self.hi = action_bounds[1].detach().cpu().numpy().astype(np.float64)
        self.q_lo = np.asarray(q_limits[0], dtype=np.float64)
        self.q_hi = np.asarray(q_limits[1], dtype=np.float64)
        self.w = np.array([1.0, 1.0, 1.0, radius_rho, radius_rho, radius_rho])  # (6,) W
        self.damp = damping**2 * np.eye(6)
        self.rate_lin = cfg.acceleration * self.dts  # (H,) [m/s] per step
        self.rate_ang = cfg.acceleration / radius_rho * self.dts  # (H,) [rad/s] per step
        self.null_keep = np.exp(-self.dts / cfg.self_motion_time_constant)  # (H,) self-motion kept per step
        self.bounds: MotionBounds | None = None
        self.counts = dict.fromkeys(("proposed", "far", *DROPS), 0)
        self._dtype, self._device = dts.dtype, dts.device

    def keep_within(self, bounds: MotionBounds | None) -> None:
        """Check the guide's knots against ``bounds`` as the controller loop checks every sent knot
        (:meth:`~cvmpc_ros.control.motion_bounds.MotionBounds.check`, measured from the guide's start;
        the controller's planner passes the bounds it keeps); None: no such check."""
        self.bounds = bounds

    def __call__(self, q: torch.Tensor, dq: torch.Tensor, ddq: torch.Tensor | None, goal: torch.Tensor
                 ) -> torch.Tensor | None:
        """(1, H, nq) [rad/s^2] the guide from the start (q, dq, ddq) (nq,) towards ``goal`` (3,)
        [m], or None where it is not proposed: the tray farther than ``radius`` from the goal, or
        the guide's rollout failing a check of the module docstring."""
        q_h = q.detach().cpu().numpy().astype(np.float64)
        v_h = dq.detach().cpu().numpy().astype(np.float64)
        a_prev = np.zeros_like(v_h) if ddq is None else ddq.detach().cpu().numpy().astype(np.float64)
        g = goal.detach().cpu().numpy().astype(np.float64)
        p, R, J = self.pose_jacobian(q_h)
        d0 = float(np.linalg.norm(g - p))
        if d0 > self.cfg.radius:
            self.counts["far"] += 1
            return None
        xi = J @ v_h  # (6,) the start's tray twist [v; w]
        tau_l = self.cfg.level_time_constant
        H, nq = self.dts.shape[0], v_h.shape[0]
        acts = np.empty((H, nq))
        qs = np.empty((H + 1, nq))
        qs[0] = q_h
        w_ref = np.zeros(3)  # [rad/s] the levelling rate
        for h in range(H):
            if h:
                p, R, J = self.pose_jacobian(q_h)
            jw = J * self.w[:, None]
            to = g - p
            d = math.sqrt(to @ to)
            v_ref = to * (self.goal.speed_at(d) / (d + 1e-9))
            w_ref[0], w_ref[1] = R[1, 2] / tau_l, -R[0, 2] / tau_l  # n x z, n = R e_z
            dv, dw = v_ref - xi[:3], w_ref - xi[3:]
            xi[:3] += dv * min(1.0, self.rate_lin[h] / (math.sqrt(dv @ dv) + 1e-12))
            xi[3:] += dw * min(1.0, self.rate_ang[h] / (math.sqrt(dw @ dw) + 1e-12))
            # pinv (W xi) + keep * (v - pinv jw v), pinv = jw^T (jw jw^T + damp)^-1: one 6 x 6 solve
            keep = self.null_keep[h]
            dq_target = keep * v_h + jw.T @ np.linalg.solve(jw @ jw.T + self.damp, self.w * xi - keep * (jw @ v_h))
            dt = self.dts[h]
            # the knot acceleration of the step's mean slope to dq_target (the exact trapezoid inverse,
            # 2 (dq_target - dq) / dt - a_prev, rings at the knot rate from any start acceleration;
            # this one lags by about a step and any error decays by half per step)
            a = np.clip((dq_target - v_h) / dt, self.lo, self.hi)
            q_h = q_h + dt * v_h + dt * dt * (2.0 * a_prev + a) / 6.0  # the rollout's integration
            v_h = v_h + dt * (a_prev + a) / 2.0
            a_prev = a
            acts[h] = a
            qs[h + 1] = q_h
        why = self._dropped(qs, g, d0)
        self.counts[why or "proposed"] += 1
        if why:
            return None
        return torch.as_tensor(acts, dtype=self._dtype, device=self._device).unsqueeze(0)

    def _dropped(self, qs: np.ndarray, g: np.ndarray, d0: float) -> str:
        """'' where the guide's knots qs (H + 1, nq) (the start first) pass the module docstring's
        checks, else the first failed one of :data:`DROPS`."""
        if float(np.linalg.norm(g - self.pose_jacobian(qs[-1])[0])) > max(d0, 1e-3):
            return "progress"
        room = np.minimum(qs - self.q_lo, self.q_hi - qs)  # (H + 1, nq) [rad] to the nearer limit
        if np.any(room[1:] < np.minimum(room[0], self.cfg.joint_margin) - 1e-9):
            return "joints"
        if self.bounds is not None and self.bounds.check(qs[1:], ref=self.bounds.reference(qs[0])):
            return "bounds"
        return ""
