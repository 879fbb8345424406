"""The rolled-out trajectories that cost terms read."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from cvmpc_ros.robot.kinematics import TrayState


@dataclass
class RolloutTrajectory:
    """N particles x H steps of joint and tray states, all on one device.

    Joint quantities are (N, H, nq); tray quantities (N, H, 3) / (N, H, 3, 3); ``dt`` is (H,)
    [s] and ``t`` (H,) [s] the time of each state from now. ``goal`` is (3,) [m] in world.
    """

    q: torch.Tensor  #: (N, H, nq) [rad]
    dq: torch.Tensor  #: (N, H, nq) [rad/s]
    ddq: torch.Tensor  #: (N, H, nq) [rad/s^2]
    tray: TrayState  #: fields (N, H, ...)
    dt: torch.Tensor  #: (H,) [s]
    t: torch.Tensor  #: (H,) [s] time of state h, t[h] = sum(dt[:h+1])
    goal: torch.Tensor  #: (3,) [m]
    jacobian: torch.Tensor | None = None  #: (N, H, 6, nq) when a cost asked for it
