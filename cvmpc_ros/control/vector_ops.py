"""Small-vector operations for the rollout costs' hot path (fast on a CPU for (..., 3) batches)."""

from __future__ import annotations

import torch


def norm(x: torch.Tensor) -> torch.Tensor:
    """(...,) Euclidean norm over the last axis of (..., d).

    ``torch.linalg.vector_norm`` over a last axis of 2 or 3 took 250-400 us for 4000 float32
    vectors on this project's CPU (its reduction kernel), sqrt of the summed squares about 12 us.
    """
    return x.square().sum(-1).sqrt()


def rotate_back(R: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """(..., 3) R^T x for rotations R (..., 3, 3) and vectors x (..., 3).

    Three scaled rows of R: the same sum in the same order as the batched (3, 3) @ (3, 1) product
    (bit-identical on this project's CPU, float32 and float64), at a third of its time for 4000
    float32 states.
    """
    return R[..., 0, :] * x[..., 0:1] + R[..., 1, :] * x[..., 1:2] + R[..., 2, :] * x[..., 2:3]
