"""Timing of the MPPI optimizer's own work (sampling, weighting, update) per control step."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import torch

from cvmpc_ros.mpc.optimizer import MPPI, MPPIConfig


class _QuadraticRollout:
    """Trivial cost ``c_{n,h} = ||a_{n,h} - target||²`` that records the time spent in it."""

    def __init__(self, nu: int, device: torch.device, dtype: torch.dtype, sync: bool,
                 clock: Callable[[], float] = time.perf_counter):
        self.action_dim = nu
        self.action_bounds = (
            torch.full((nu,), -2.0, device=device, dtype=dtype),
            torch.full((nu,), 2.0, device=device, dtype=dtype),
        )
        self.target = torch.linspace(-0.5, 0.5, nu, device=device, dtype=dtype)
        self.sync = sync
        self.clock = clock
        self.seconds = 0.0
        self.calls = 0

    def cost(self, state: Any, actions: torch.Tensor) -> torch.Tensor:
        t0 = self.clock()
        c = (actions - self.target).square().sum(-1)
        if self.sync:
            torch.cuda.synchronize()
        self.seconds += self.clock() - t0
        self.calls += 1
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
    clock: Callable[[], float] = time.perf_counter,
) -> dict[str, Any]:
    """Median per-step time of ``MPPI.optimize`` + ``shift`` with a trivial quadratic cost.

    Args:
        N, H, nu: particles, horizon steps, action dimensions (STORM Franka: 500, 30, 7).
        device: torch device ('cpu', 'cuda', ...).
        steps: timed control steps (≥ 50 for the medians); warmup: untimed steps before them.
        noise: ``MPPIConfig.noise`` kind.

    Returns a dict: ``step_ms`` (median wall time of optimize + shift + action), ``cost_ms``
    (median time inside the cost, which is negligible here), ``overhead_ms`` (median of
    step − cost: the optimizer's own time), ``overhead_p90_ms``; the per-step lists behind them
    (``step_ms_all``, ``cost_ms_all``, ``overhead_ms_all``, in order, each step's overhead its
    step minus its cost), ``cost_calls`` (cost evaluations per timed step); and the settings
    (``N``, ``H``, ``nu``, ``device``, ``dtype``, ``noise``, ``torch_threads``, ``steps``).
    On CUDA each step ends with the optimizer's one host sync, so times are real. ``clock``
    (seconds) times both the step and the cost (a test passes a fake one).
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    dev = torch.device(device)
    roll = _QuadraticRollout(nu, dev, dtype, sync=dev.type == "cuda", clock=clock)
    cfg = MPPIConfig(num_particles=N, horizon=H, noise=noise, init_std=0.3, seed=seed)
    mppi = MPPI(cfg, roll, device=dev, dtype=dtype)
    step_ms: list[float] = []
    cost_ms: list[float] = []
    calls: list[int] = []
    for k in range(warmup + steps):
        roll.seconds = 0.0
        roll.calls = 0
        t0 = clock()
        mppi.optimize(None)
        a = mppi.action()
        mppi.shift()
        if dev.type == "cuda":
            torch.cuda.synchronize()
        dt = clock() - t0
        del a
        if k >= warmup:
            step_ms.append(dt * 1e3)
            cost_ms.append(roll.seconds * 1e3)
            calls.append(roll.calls)
    per_step = [s - c for s, c in zip(step_ms, cost_ms, strict=True)]
    overhead = sorted(per_step)
    return {
        "step_ms": statistics.median(step_ms),
        "cost_ms": statistics.median(cost_ms),
        "overhead_ms": statistics.median(overhead),
        "overhead_p90_ms": overhead[min(len(overhead) - 1, int(0.9 * len(overhead)))],
        "step_ms_all": step_ms,
        "cost_ms_all": cost_ms,
        "overhead_ms_all": per_step,
        "cost_calls": statistics.median(calls),
        "N": N,
        "H": H,
        "nu": nu,
        "device": str(dev),
        "dtype": str(dtype).removeprefix("torch."),
        "noise": noise,
        "torch_threads": torch.get_num_threads(),
        "steps": steps,
    }
