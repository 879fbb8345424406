"""Tray goal position (STORM's L2 goal cost) and a level tray near the goal."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.control.vector_ops import norm
from cvmpc_ros.yamlio import ranged


@dataclass(frozen=True)
class GoalCostConfig:
    weight: float = ranged(100.0, ge=0.0)  #: [1/m] on ||p - goal||
    terminal_weight: float = ranged(0.0, ge=0.0)  #: [1/m] extra weight on the last step's distance
    level_weight: float = ranged(0.0, ge=0.0)  #: [-] on (1 - cos tilt) within ``level_radius`` of the goal
    level_radius: float = ranged(0.1, gt=0.0)  #: [m] (> 0: the ramp divides by it)
    rest_weight: float = ranged(0.0, ge=0.0)  #: [s/m] on ||[v; w]|| within ``level_radius`` of the goal


class GoalCost:
    """weight * ||p_h - goal|| (+ terminal_weight at h = H-1); near the goal also a level tray
    (level_weight * (1 - cos tilt)) at rest (rest_weight * ||[v; w]||), both ramped in linearly
    from ``level_radius`` to the goal."""

    name: ClassVar[str] = "goal"
    needs_jacobian: ClassVar[bool] = False

    def __init__(self, cfg: GoalCostConfig):
        self.cfg = cfg

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        d = norm(traj.tray.p - traj.goal)  # (N, H)
        c = self.cfg.weight * d
        if self.cfg.terminal_weight:
            c[:, -1] = c[:, -1] + self.cfg.terminal_weight * d[:, -1]
        near = torch.clamp(1.0 - d / self.cfg.level_radius, min=0.0)
        tilt = 1.0 - traj.tray.R[..., 2, 2]
        twist = torch.sqrt(traj.tray.v.square().sum(-1) + traj.tray.w.square().sum(-1) + 1e-12)
        return c + near * (self.cfg.level_weight * tilt + self.cfg.rest_weight * twist)
