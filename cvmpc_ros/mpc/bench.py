"""Timing of the MPPI optimizer's own work (sampling, weighting, update) per control step."""

from __future__ import annotations

import statistics
import time
from typing import Any

import torch

from cvmpc_ros.mpc.optimizer import MPPI, MPPIConfig


class _QuadraticRollout:
    """Trivial cost ``c_{n,h} = ||a_{n,h} - target||²`` that records the time spent in it."""

    def __init__(self, nu: int, device: torch.device, dtype: torch.dtype, sync: bool):
        self.action_dim = nu
        self.action_bounds = (
            torch.full((nu,), -2.0, device=device, dtype=dtype),
            torch.full((nu,), 2.0, device=device, dtype=dtype),
        )
        self.target = torch.linspace(-0.5, 0.5, nu, device=device, dtype=dtype)
        self.sync = sync
        self.seconds = 0.0

    def cost(self, state: Any, actions: torch.Tensor) -> torch.Tensor:
        t0 = time.perf_counter()
        c = (actions - self.target).square().sum(-1)
        if self.sync:
            torch.cuda.synchronize()
        self.seconds += time.perf_counter() - t0
        return c


def bench_optimizer_overhead(
    N: int = 500,
    H: int = 30,
    nu: int = 7,
    device: str = "cpu",
    *,
    steps: int = 100,
    warmup: int = 10,
    noise: str = "halton_bspline",
    dtype: torch.dtype = torch.float32,
    seed: int = 0,
) -> dict[str, Any]:
    """Median per-step time of ``MPPI.optimize`` + ``shift`` with a trivial quadratic cost.

    Args:
        N, H, nu: particles, horizon steps, action dimensions (STORM Franka: 500, 30, 7).
        device: torch device ('cpu', 'cuda', ...).
        steps: timed control steps (≥ 50 for the medians); warmup: untimed steps before them.
        noise: ``MPPIConfig.noise`` kind.

    Returns a dict: ``step_ms`` (median wall time of optimize + shift + action), ``cost_ms``
    (median time inside the cost, which is negligible here), ``overhead_ms`` (median of
    step − cost: the optimizer's own time), ``overhead_p90_ms``, and the settings
    (``N``, ``H``, ``nu``, ``device``, ``dtype``, ``noise``, ``torch_threads``, ``steps``).
    On CUDA each step ends with the optimizer's one host sync, so times are real.
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    dev = torch.device(device)
    roll = _QuadraticRollout(nu, dev, dtype, sync=dev.type == "cuda")
    cfg = MPPIConfig(num_particles=N, horizon=H, noise=noise, init_std=0.3, seed=seed)
    mppi = MPPI(cfg, roll, device=dev, dtype=dtype)
    step_ms: list[float] = []
    cost_ms: list[float] = []
    for k in range(warmup + steps):
        roll.seconds = 0.0
        t0 = time.perf_counter()
        mppi.optimize(None)
        a = mppi.action()
        mppi.shift()
        if dev.type == "cuda":
            torch.cuda.synchronize()
        dt = time.perf_counter() - t0
        del a
        if k >= warmup:
            step_ms.append(dt * 1e3)
            cost_ms.append(roll.seconds * 1e3)
    overhead = sorted(s - c for s, c in zip(step_ms, cost_ms, strict=True))
    return {
        "step_ms": statistics.median(step_ms),
        "cost_ms": statistics.median(cost_ms),
        "overhead_ms": statistics.median(overhead),
        "overhead_p90_ms": overhead[min(len(overhead) - 1, int(0.9 * len(overhead)))],
        "N": N,
        "H": H,
        "nu": nu,
        "device": str(dev),
        "dtype": str(dtype).removeprefix("torch."),
        "noise": noise,
        "torch_threads": torch.get_num_threads(),
        "steps": steps,
    }
