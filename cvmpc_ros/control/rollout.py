"""The Panda rollout: joint-acceleration sequences -> joint states -> tray states -> costs.

Implements the optimizer's ``Rollout`` protocol (:mod:`cvmpc_ros.mpc.optimizer`): no Python
loop over particles or steps; semi-implicit Euler as triangular matrix products:
    dq_h = dq_0 + sum_{k<=h} ddq_k dt_k,   q_h = q_0 + sum_{k<=h} dq_k dt_k.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from cvmpc_ros.control.costs.base import CostTerm
from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.robot.kinematics import TrayKinematics


@dataclass
class RolloutState:
    """What the rollout starts from: the current joint target and the goal."""

    q: torch.Tensor  #: (nq,) [rad]
    dq: torch.Tensor  #: (nq,) [rad/s]
    goal: torch.Tensor  #: (3,) [m] tray goal position, world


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
    """

    def __init__(
        self,
        kinematics: TrayKinematics,
        costs: Sequence[CostTerm],
        dts: Sequence[float],
        acc_limit: torch.Tensor,
    ):
        self.kin = kinematics
        self.costs = list(costs)
        dev, dt = kinematics.device, kinematics.dtype
        self.dt = torch.tensor(list(dts), dtype=dt, device=dev)  # (H,)
        self.t = torch.cumsum(self.dt, 0)
        H = len(dts)
        self.horizon = H
        # Semi-implicit Euler: dq_h = dq0 + sum_{k <= h} dt_k ddq_k, q_h = q0 + sum_{k <= h} dt_k dq_k.
        self._dt_col = self.dt.unsqueeze(-1)  # (H, 1)
        self.action_dim = kinematics.nq
        lim = acc_limit.to(dtype=dt, device=dev)
        self.action_bounds = (-lim, lim)
        self.need_jacobian = any(c.needs_jacobian for c in self.costs)

    def integrate(
        self, q0: torch.Tensor, dq0: torch.Tensor, ddq: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(q, dq), each (N, H, nq), from (nq,) start and (N, H, nq) accelerations."""
        dt = self._dt_col  # (H, 1)
        dq = dq0 + torch.cumsum(ddq * dt, dim=1)
        q = q0 + torch.cumsum(dq * dt, dim=1)
        return q, dq

    def trajectory(self, state: RolloutState, actions: torch.Tensor) -> RolloutTrajectory:
        q, dq = self.integrate(state.q, state.dq, actions)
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
