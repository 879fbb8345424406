"""Retract / null-space posture: a weak pull towards a rest configuration."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.yamlio import ranged


@dataclass(frozen=True)
class PostureCostConfig:
    weight: float = ranged(1.0, ge=0.0)  #: [1/rad^2]


class PostureCost:
    """weight * ||q_h - q_rest||^2."""

    name: ClassVar[str] = "posture"
    needs_jacobian: ClassVar[bool] = False

    def __init__(self, cfg: PostureCostConfig, q_rest: torch.Tensor):
        self.cfg = cfg
        self.q_rest = q_rest

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        return self.cfg.weight * (traj.q - self.q_rest).square().sum(-1)
