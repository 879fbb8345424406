"""Small-vector operations for the rollout costs' hot path (fast on a CPU for (..., 3) batches)."""

from __future__ import annotations

import torch


def norm(x: torch.Tensor) -> torch.Tensor:
    """(...,) Euclidean norm over the last axis of (..., d).

    ``torch.linalg.vector_norm`` over a last axis of 2 or 3 took 250-400 us for 4000 float32
    vectors on this project's CPU (its reduction kernel), sqrt of the summed squares about 12 us.
    """
    return x.square().sum(-1).sqrt()
