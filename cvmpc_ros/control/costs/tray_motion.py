"""Tray velocity and tray orientation ("keep it level") costs."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.control.vector_ops import norm
from cvmpc_ros.yamlio import ranged


@dataclass(frozen=True)
class TrayVelocityCostConfig:
    weight: float = ranged(0.0, ge=0.0)  #: [s^2/m^2] on ||v||^2
    limit_weight: float = ranged(1000.0, ge=0.0)  #: [-] on the squared excess over the Cartesian limits
    linear_limit: float = ranged(1.5, gt=0.0)  #: [m/s] (> 0: a limit of 0 forbids moving the tray at all)
    angular_limit: float = ranged(2.2, gt=0.0)  #: [rad/s] (> 0: likewise)


class TrayVelocityCost:
    name: ClassVar[str] = "tray_velocity"
    needs_jacobian: ClassVar[bool] = False

    def __init__(self, cfg: TrayVelocityCostConfig):
        self.cfg = cfg

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        v = norm(traj.tray.v)
        w = norm(traj.tray.w)
        over = torch.relu(v - self.cfg.linear_limit).square() + torch.relu(w - self.cfg.angular_limit).square()
        return self.cfg.weight * v.square() + self.cfg.limit_weight * over


@dataclass(frozen=True)
class OrientationCostConfig:
    weight: float = ranged(0.0, ge=0.0)  #: [-] on (1 - cos tilt), tilt = angle(tray normal, world z)


class OrientationCost:
    name: ClassVar[str] = "orientation"
    needs_jacobian: ClassVar[bool] = False

    def __init__(self, cfg: OrientationCostConfig):
        self.cfg = cfg

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        return self.cfg.weight * (1.0 - traj.tray.R[..., 2, 2])
