"""Stop cost: at every step the arm must be able to brake to rest within the remaining horizon."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.yamlio import ranged


@dataclass(frozen=True)
class StopCostConfig:
    weight: float = ranged(100.0, ge=0.0)  #: [-] on the squared excess velocity
    #: [-] of the acceleration limit assumed for braking: (0, 1], no braking beyond the limit
    acceleration_fraction: float = ranged(0.5, gt=0.0, le=1.0)


class StopCost:
    """weight * sum_j relu(|dq_h,j| - a_j * (T - t_h))^2: velocity that cannot be braked in time."""

    name: ClassVar[str] = "stop"
    needs_jacobian: ClassVar[bool] = False

    def __init__(self, cfg: StopCostConfig, a_max: torch.Tensor, t: torch.Tensor):
        self.cfg = cfg
        remaining = (t[-1] - t + (t[1] - t[0])).unsqueeze(-1)  # (H, 1) [s]
        self.v_brake = a_max * cfg.acceleration_fraction * remaining  # (H, nq)

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        return self.cfg.weight * torch.relu(traj.dq.abs() - self.v_brake).square().sum(-1)
