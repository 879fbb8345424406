"""The Panda rollout: joint-acceleration sequences -> joint states -> tray states -> costs.

Implements the optimizer's ``Rollout`` protocol (:mod:`cvmpc_ros.mpc.optimizer`): no Python
loop over particles or steps. The joint motion is what the robot executes: action ``ddq_h`` is the
joint acceleration at the *end* of step h, and the acceleration ramps linearly from the previous
knot's value ``a_{h-1}`` (``a_{-1}`` = the start state's acceleration) over the step of length
``dt_h`` (constant jerk), integrated exactly as cumulative sums:

    dq_{h+1} = dq_h + dt_h (a_{h-1} + a_h) / 2,
    q_{h+1}  = q_h + dt_h dq_h + dt_h^2 (2 a_{h-1} + a_h) / 6.

Each knot (q, dq, ddq) is then an exact state of a C2 trajectory, which a joint_trajectory_controller's
quintic spline between consecutive points reproduces exactly (a quintic matching the ends of a
cubic is that cubic): the rollout, the commanded points and the executed motion are one trajectory.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from cvmpc_ros.control.approach_guide import ApproachGuide
from cvmpc_ros.control.costs.base import CostTerm
from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.robot.kinematics import TrayKinematics


@dataclass
class RolloutState:
    """What the rollout starts from: the current joint target and the goal."""

    q: torch.Tensor  #: (nq,) [rad]
    dq: torch.Tensor  #: (nq,) [rad/s]
    goal: torch.Tensor  #: (3,) [m] tray goal position, world
    ddq: torch.Tensor | None = None  #: (nq,) [rad/s^2] acceleration at the start (None: zero)


def dt_schedule(horizon: int, dt: float, n_uniform: int, dt_max: float) -> list[float]:
    """STORM-style steps: ``n_uniform`` steps of ``dt``, then growing linearly to ``dt_max``."""
    n_uniform = min(n_uniform, horizon)
    rest = horizon - n_uniform
    steps = [dt] * n_uniform
    for k in range(1, rest + 1):
        steps.append(dt + (dt_max - dt) * k / rest)
    return steps


class PandaRollout:
    """Integrates (N, H, nq) joint accelerations and sums the cost terms into (N, H).

    Args:
        kinematics: the batched tray kinematics (its dtype/device are used throughout).
        costs: cost terms; each returns (N, H) already weighted.
        dts: (H,) [s] step lengths.
        acc_limit: (nq,) [rad/s^2] bounds the optimizer clamps actions to.
        basis_radius: [m] rho of :meth:`noise_basis`.
        basis_damping: [m] lambda of :meth:`noise_basis`'s damped pseudo-inverse.
        approach_guide: where given, near the goal one of :meth:`guide_actions`' particles is its
            approach (:mod:`cvmpc_ros.control.approach_guide`) instead of the longest stop.
    """

    def __init__(
        self,
        kinematics: TrayKinematics,
        costs: Sequence[CostTerm],
        dts: Sequence[float],
        acc_limit: torch.Tensor,
        basis_radius: float = 0.5,
        basis_damping: float = 0.05,
        approach_guide: ApproachGuide | None = None,
    ):
        self.kin = kinematics
        self.costs = list(costs)
        dev, dt = kinematics.device, kinematics.dtype
        self.dt = torch.tensor(list(dts), dtype=dt, device=dev)  # (H,)
        self.t = torch.cumsum(self.dt, 0)
        H = len(dts)
        self.horizon = H
        self._dt_col = self.dt.unsqueeze(-1)  # (H, 1)
        self._dt_half = self._dt_col / 2.0
        self._dt2_6 = self._dt_col ** 2 / 6.0
        self.action_dim = kinematics.nq
        lim = acc_limit.to(dtype=dt, device=dev)
        self.action_bounds = (-lim, lim)
        self.need_jacobian = any(c.needs_jacobian for c in self.costs)
        self._basis_w = torch.tensor([1.0, 1.0, 1.0, basis_radius, basis_radius, basis_radius], dtype=dt,
                                     device=dev).unsqueeze(-1)  # (6, 1) W
        self._basis_damp = basis_damping**2 * torch.eye(6, dtype=dt, device=dev)
        # guide_actions: braking on knots 0..m (0-based) changes the velocity by -c S_m, S_m =
        # dt_0/2 + dt_1 + ... + dt_m + dt_{m+1}/2 (the last half ramp is absent at m = H-1)
        nxt = torch.cat([self.dt[1:], self.dt.new_zeros(1)])
        self._brake_time = self.dt[0] / 2.0 + torch.cumsum(self.dt, 0) - self.dt[0] + nxt / 2.0  # (H,) [s]
        self._knots = torch.arange(H, device=dev)
        self.approach_guide = approach_guide

    def noise_basis(self, state: RolloutState) -> torch.Tensor:
        """(nq, nq) the sampling basis M at the start state: its first 6 columns are the damped
        pseudo-inverse of the weighted tray Jacobian W J (W = diag(1, 1, 1, rho, rho, rho)), so a
        unit coordinate is 1 m/s^2 of tray acceleration or rho * 1 rad/s^2 of angular acceleration;
        the last is the unit null-space direction of W J (1 rad/s^2 of self-motion). Sampling in it
        makes straight, non-rotating tray motions as likely as any other (joint-space noise turns
        the tray about the vertical with every base-joint motion)."""
        _, jac = self.kin.forward_with_jacobian(state.q, state.dq, torch.zeros_like(state.dq))  # (6, nq)
        jw = jac * self._basis_w
        pinv = jw.T @ torch.linalg.inv(jw @ jw.T + self._basis_damp)  # (nq, 6)
        null = torch.linalg.svd(jw, full_matrices=True).Vh[-1]  # (nq,) unit, W J null = 0
        return torch.cat([pinv, null.unsqueeze(-1)], dim=1)

    def guide_actions(self, state: RolloutState, n: int) -> torch.Tensor:
        """(n, H, nq) [rad/s^2] the guides: :meth:`stop_actions`, the last of them replaced by the
        approach guide's particle where the rollout has one and the tray is within its radius."""
        approach = None if self.approach_guide is None or n < 1 else self.approach_guide(
            state.q.to(dtype=self.dt.dtype, device=self.dt.device),
            state.dq.to(dtype=self.dt.dtype, device=self.dt.device),
            None if state.ddq is None else state.ddq.to(dtype=self.dt.dtype, device=self.dt.device),
            state.goal.to(dtype=self.dt.dtype, device=self.dt.device))
        if approach is None:
            return self.stop_actions(state, n)
        return torch.cat([self.stop_actions(state, n - 1), approach])

    def stop_actions(self, state: RolloutState, n: int) -> torch.Tensor:
        """(n, H, nq) [rad/s^2] braking sequences: guide k holds the acceleration -c_k on its first m_k
        knots and zero after, c_k chosen so that the rollout's integration (linear ramps between
        knots, from the start acceleration) is exactly at rest from knot m_k + 1 on; m_k is the
        fewest knots whose braking time S_m (the ramps' effective duration) reaches T_k = 2^k T_0, T_0
        the shortest stop at half the action bounds (at least one step). With a zero start
        acceleration every joint keeps its share of the start velocity: a straight stop in joint
        space, which the Gaussian around a moving mean rarely draws, and near the goal the motion
        that ends the arm's drift in its self-motion."""
        dq0 = state.dq.to(dtype=self.dt.dtype, device=self.dt.device)
        a0 = torch.zeros_like(dq0) if state.ddq is None else state.ddq.to(dtype=dq0.dtype, device=dq0.device)
        t0 = torch.clamp((dq0.abs() / (0.5 * self.action_bounds[1])).max(), min=float(self.dt[0]))
        t_stop = t0 * 2.0 ** torch.arange(n, dtype=dq0.dtype, device=dq0.device)  # (n,) [s]
        m = torch.clamp(torch.searchsorted(self._brake_time, t_stop), max=self.horizon - 1)  # (n,) last on-knot
        c = (dq0 + self._dt_col[0] / 2.0 * a0) / self._brake_time[m].unsqueeze(-1)  # (n, nq)
        on = self._knots.unsqueeze(0) <= m.unsqueeze(-1)  # (n, H)
        return torch.where(on.unsqueeze(-1), -c.unsqueeze(1), torch.zeros((), dtype=dq0.dtype))

    def integrate(
        self, q0: torch.Tensor, dq0: torch.Tensor, ddq: torch.Tensor, ddq0: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(q, dq), each (N, H, nq), at the knots 1..H from the (nq,) start (q0, dq0, ddq0) and the
        (N, H, nq) knot accelerations (linear ramps in between; see the module docstring)."""
        a0 = torch.zeros_like(dq0) if ddq0 is None else ddq0
        a_prev = torch.cat([a0.expand(ddq.shape[0], 1, ddq.shape[2]), ddq[:, :-1]], dim=1)
        dq = dq0 + torch.cumsum(self._dt_half * (a_prev + ddq), dim=1)
        dq_prev = torch.cat([dq0.expand(ddq.shape[0], 1, ddq.shape[2]), dq[:, :-1]], dim=1)
        q = q0 + torch.cumsum(self._dt_col * dq_prev + self._dt2_6 * (2.0 * a_prev + ddq), dim=1)
        return q, dq

    def trajectory(self, state: RolloutState, actions: torch.Tensor) -> RolloutTrajectory:
        q, dq = self.integrate(state.q, state.dq, actions, state.ddq)
        jac = None
        if self.need_jacobian:
            tray, jac = self.kin.forward_with_jacobian(q, dq, actions)
        else:
            tray = self.kin(q, dq, actions)
        return RolloutTrajectory(q=q, dq=dq, ddq=actions, tray=tray, dt=self.dt, t=self.t,
                                 goal=state.goal, jacobian=jac)

    def cost(self, state: RolloutState, actions: torch.Tensor) -> torch.Tensor:
        """(N, H) summed, weighted per-step costs of (N, H, nq) acceleration sequences."""
        traj = self.trajectory(state, actions)
        total = self.costs[0](traj)
        for c in self.costs[1:]:
            total = total + c(traj)
        return total

    def cost_terms(self, state: RolloutState, actions: torch.Tensor) -> dict[str, torch.Tensor]:
        """Each term's (N, H) cost separately (diagnostics, tests)."""
        traj = self.trajectory(state, actions)
        return {c.name: c(traj) for c in self.costs}
