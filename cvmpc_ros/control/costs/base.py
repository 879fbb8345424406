"""The cost-term interface."""

from __future__ import annotations

from typing import ClassVar, Protocol

import torch

from cvmpc_ros.control.trajectory import RolloutTrajectory


class CostTerm(Protocol):
    """A weighted per-step cost over rolled-out trajectories."""

    name: ClassVar[str]
    needs_jacobian: ClassVar[bool]

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        """(N, H) weighted cost."""
        ...
