"""Manipulability: keep away from singularities (STORM's relu(threshold - sqrt(det(J J^T))))."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from cvmpc_ros.control.trajectory import RolloutTrajectory


@dataclass(frozen=True)
class ManipulabilityCostConfig:
    weight: float = 30.0  #: [-]
    threshold: float = 0.05  #: [m^3 rad^3] Yoshikawa measure below which it costs


class ManipulabilityCost:
    name: ClassVar[str] = "manipulability"
    needs_jacobian: ClassVar[bool] = True

    def __init__(self, cfg: ManipulabilityCostConfig):
        self.cfg = cfg

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        assert traj.jacobian is not None
        J = traj.jacobian
        m = torch.sqrt(torch.clamp(torch.linalg.det(J @ J.transpose(-1, -2)), min=0.0))
        return self.cfg.weight * torch.relu(self.cfg.threshold - m)
