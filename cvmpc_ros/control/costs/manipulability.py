"""Manipulability: keep away from singularities (STORM's relu(threshold - sqrt(det(J J^T))))."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.yamlio import ranged


@dataclass(frozen=True)
class ManipulabilityCostConfig:
    weight: float = ranged(30.0, ge=0.0)  #: [-]
    #: [m^3 rad^3] Yoshikawa measure below which it costs (> 0: the measure is >= 0, so 0 never costs)
    threshold: float = ranged(0.05, gt=0.0)


class ManipulabilityCost:
    name: ClassVar[str] = "manipulability"
    needs_jacobian: ClassVar[bool] = True

    def __init__(self, cfg: ManipulabilityCostConfig):
        self.cfg = cfg

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        assert traj.jacobian is not None
        m = yoshikawa(traj.jacobian)
        return self.cfg.weight * torch.relu(self.cfg.threshold - m)


def yoshikawa(J: torch.Tensor) -> torch.Tensor:
    """(...,) Yoshikawa manipulability sqrt(det(J J^T)) of (..., r, n) Jacobians (r <= n).

    Computed as the product of the row norms left by Gram-Schmidt on J's rows (the diagonal of the
    Cholesky factor of J J^T), with the batch as the last, contiguous axis: about 70 elementwise
    ops on the whole batch instead of a batched matmul and LU per state (4x slower on a CPU for
    4000 states). Rows that are (numerically) dependent give 0.
    """
    shape, r = J.shape[:-2], J.shape[-2]
    rows = J.reshape(-1, r, J.shape[-1]).permute(1, 2, 0)  # (r, n, M)
    tiny = torch.finfo(J.dtype).tiny
    basis: list[torch.Tensor] = []
    m = torch.ones(rows.shape[-1], dtype=J.dtype, device=J.device)
    for k in range(r):
        u = rows[k]
        for e in basis:
            u = torch.addcmul(u, (u * e).sum(0), e, value=-1.0)  # u - (u . e) e
        n = torch.sqrt((u * u).sum(0))
        m = m * n
        if k + 1 < r:
            basis.append(u / torch.clamp(n, min=tiny))
    return m.reshape(shape)
