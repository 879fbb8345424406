"""Joint position / velocity / acceleration bounds with margins (STORM's bound cost)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.yamlio import ranged


@dataclass(frozen=True)
class JointLimitCostConfig:
    weight: float = ranged(1000.0, ge=0.0)  #: [-] on the summed squared excess
    position_margin: float = ranged(0.1, ge=0.0)  #: [rad] inside the URDF limits (0: at them)
    velocity_fraction: float = ranged(0.9, gt=0.0, le=1.0)  #: [-] of the datasheet velocity limit
    acceleration_fraction: float = ranged(1.0, gt=0.0, le=1.0)  #: [-] of the datasheet acceleration limit


class JointLimitCost:
    """weight * sum_j (relu(|x_j| - bound_j))^2 for q (against lower/upper), dq and ddq."""

    name: ClassVar[str] = "joint_limits"
    needs_jacobian: ClassVar[bool] = False

    def __init__(self, cfg: JointLimitCostConfig, q_lower: torch.Tensor, q_upper: torch.Tensor,
                 v_max: torch.Tensor, a_max: torch.Tensor):
        self.cfg = cfg
        self.lo = q_lower + cfg.position_margin
        self.hi = q_upper - cfg.position_margin
        self.v = v_max * cfg.velocity_fraction
        self.a = a_max * cfg.acceleration_fraction

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        q, dq, ddq = traj.q, traj.dq, traj.ddq
        ex = torch.relu(q - self.hi) + torch.relu(self.lo - q)
        ev = torch.relu(dq.abs() - self.v)
        ea = torch.relu(ddq.abs() - self.a)
        return self.cfg.weight * (ex.square() + ev.square() + 0.01 * ea.square()).sum(-1)
