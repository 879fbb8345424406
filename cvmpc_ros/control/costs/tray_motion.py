"""Tray velocity and tray orientation ("keep it level") costs."""

from __future__ import annotations

import math
from collections.abc import Callable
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
    #: [1/deg^2] on the squared tilt beyond ``tilt_limit``: a bound the controller is told (for an
    #: object on a level-at-rest tray, its static friction angle atan(mu) with a margin)
    limit_weight: float = ranged(0.0, ge=0.0)
    tilt_limit: float = ranged(15.0, gt=0.0, le=90.0)  #: [deg]


class OrientationCost:
    """weight * (1 - cos tilt) + limit_weight * relu(tilt - tilt_limit)^2 (tilt in degrees)."""

    name: ClassVar[str] = "orientation"
    needs_jacobian: ClassVar[bool] = False

    def __init__(self, cfg: OrientationCostConfig):
        self.cfg = cfg
        self._cos_limit = math.cos(math.radians(cfg.tilt_limit))
        # decided here: the limit part (acos, the costly part) only where it has a weight
        self._cost: Callable[[torch.Tensor], torch.Tensor] = (
            self._level_and_limit if cfg.limit_weight > 0.0 else self._level)

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        return self._cost(traj.tray.R[..., 2, 2])  # of cos tilt

    def _level(self, c: torch.Tensor) -> torch.Tensor:
        return self.cfg.weight * (1.0 - c)

    def _level_and_limit(self, c: torch.Tensor) -> torch.Tensor:
        """The level cost plus limit_weight * relu(tilt - tilt_limit)^2 [deg^2] from cos tilt ``c``:
        acos of min(c, cos limit), so the angle is only computed (and differentiated) beyond the limit."""
        tilt = torch.rad2deg(torch.acos(torch.clamp(torch.clamp(c, max=self._cos_limit), min=-1.0)))
        return self._level(c) + self.cfg.limit_weight * (tilt - self.cfg.tilt_limit).square()
