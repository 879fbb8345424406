"""The demonstrator's friction-cone cost (paper supplementary, Eq. 3-5)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from cvmpc_ros.control.friction import FrictionConeModel
from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.yamlio import ranged


@dataclass(frozen=True)
class FrictionConeCostConfig:
    weight: float = ranged(1000.0, ge=0.0)  #: [-] on the violation (in units of the object's weight)
    squared: bool = False  #: penalise violation^2 instead of violation


class FrictionConeCost:
    """weight * violation(tray state) at every rollout step; zero inside the cones."""

    name: ClassVar[str] = "friction_cone"
    needs_jacobian: ClassVar[bool] = False

    def __init__(self, cfg: FrictionConeCostConfig, model: FrictionConeModel):
        self.cfg = cfg
        self.model = model
        self._power = 2.0 if cfg.squared else 1.0

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        return self.cfg.weight * self.model.violation(traj.tray).pow(self._power)
