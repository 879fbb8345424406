"""The generic MPPI optimizer (cvmpc_ros.mpc): convergence, reproducibility, bounds, shift, noise."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np
import pytest
import torch

from cvmpc_ros.errors import ConfigError, InputError
from cvmpc_ros.mpc import MPPI, FilteredGaussianNoise, HaltonBSplineNoise, MPPIConfig, Rollout
from cvmpc_ros.mpc.bench import bench_optimizer_overhead

NOISES = ["halton_bspline", "gaussian_filtered"]
DT = 0.05  # [s] double-integrator step


class DoubleIntegrator:
    """d-D point mass, state (p, v), action = acceleration [m/s²], semi-implicit Euler with DT.

    Per-step cost after action h: q_p ||p_{h+1} - target||² + q_v ||v_{h+1}||² + r ||a_h||².
    """

    def __init__(
        self,
        target: tuple[float, ...],
        amax: float | None = None,
        q_p: float = 10.0,
        q_v: float = 1.0,
        r: float = 0.01,
        device: str = "cpu",
        dtype: torch.dtype = torch.float32,
    ):
        self.action_dim = len(target)
        self.target = torch.tensor(target, device=device, dtype=dtype)
        if amax is not None:
            self.action_bounds = (
                torch.full((self.action_dim,), -amax, device=device, dtype=dtype),
                torch.full((self.action_dim,), amax, device=device, dtype=dtype),
            )
        self.q_p, self.q_v, self.r = q_p, q_v, r

    def cost(self, state: tuple[torch.Tensor, torch.Tensor], actions: torch.Tensor) -> torch.Tensor:
        p0, v0 = state
        v = v0 + DT * torch.cumsum(actions, dim=1)
        p = p0 + DT * torch.cumsum(v, dim=1)
        return (
            self.q_p * (p - self.target).square().sum(-1)
            + self.q_v * v.square().sum(-1)
            + self.r * actions.square().sum(-1)
        )


class Recorder:
    """Wraps a rollout and keeps a copy of every action batch and cost it saw."""

    def __init__(self, inner: Any):
        self.inner = inner
        self.action_dim = inner.action_dim
        if hasattr(inner, "action_bounds"):
            self.action_bounds = inner.action_bounds
        self.actions: list[torch.Tensor] = []
        self.costs: list[torch.Tensor] = []

    def cost(self, state: Any, actions: torch.Tensor) -> torch.Tensor:
        c = self.inner.cost(state, actions)
        self.actions.append(actions.clone())
        self.costs.append(c.clone())
        return c


class FnRollout:
    def __init__(self, nu: int, fn: Any, bounds: tuple[torch.Tensor, torch.Tensor] | None = None):
        self.action_dim = nu
        self.fn = fn
        if bounds is not None:
            self.action_bounds = bounds

    def cost(self, state: Any, actions: torch.Tensor) -> torch.Tensor:
        return self.fn(actions)


def closed_loop(mppi: MPPI, steps: int, device: str = "cpu") -> tuple[torch.Tensor, torch.Tensor, list]:
    d = mppi.nu
    p = torch.zeros(d, device=device)
    v = torch.zeros(d, device=device)
    applied = []
    for _ in range(steps):
        mppi.optimize((p, v))
        a = mppi.action()
        mppi.shift()
        applied.append(a)
        v = v + DT * a
        p = p + DT * v
    return p, v, applied


# --- closed loop and optimality ------------------------------------------------------------------


@pytest.mark.parametrize("noise", NOISES)
def test_double_integrator_reaches_target_closed_loop(noise: str, device: str) -> None:
    """2-D double integrator from rest to (0.5, -0.3) m, |a| <= 2 m/s², 60 steps of 0.05 s.

    STORM sizes (N 500, H 30, β 1, step 0.98, one iteration per step), init_std 0.5 m/s².
    Tolerances: final position error < 1.5 cm and speed < 3 cm/s (measured over seeds 0..9 on
    CPU: worst 0.6 cm / 1.0 cm/s with halton_bspline, 0.1 cm / 0.2 cm/s with gaussian_filtered).
    """
    roll = DoubleIntegrator((0.5, -0.3), amax=2.0, device=device)
    cfg = MPPIConfig(num_particles=500, horizon=30, init_std=0.5, noise=noise, seed=3)
    mppi = MPPI(cfg, roll, device=device)
    p, v, applied = closed_loop(mppi, 60, device)
    assert float((p - roll.target).norm()) < 0.015
    assert float(v.norm()) < 0.03
    assert all(float(a.abs().max()) <= 2.0 + 1e-6 for a in applied)
    assert p.device.type == torch.device(device).type


def _lqr_problem(H: int, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """1-D double integrator from rest to 0.5 m as linear least squares: J(a) = ||A a - b||²."""
    q_p, q_v, r, target = 10.0, 1.0, 0.01, 0.5
    low = np.tril(np.ones((H, H)))
    s_v = DT * low  # v_{h+1} = S_v a
    s_p = DT * low @ s_v  # p_{h+1} = S_p a
    w = gamma ** np.arange(H)
    rows = [np.sqrt(w * q)[:, None] * m for q, m in ((q_p, s_p), (q_v, s_v), (r, np.eye(H)))]
    A = np.vstack(rows)
    b = np.concatenate([np.sqrt(w * q_p) * target, np.zeros(2 * H)])
    return A, b


def _run_static(noise: str, H: int, gamma: float, iterations: int) -> np.ndarray:
    roll = DoubleIntegrator((0.5,), dtype=torch.float64)
    cfg = MPPIConfig(
        num_particles=500, horizon=H, gamma=gamma, beta=0.1, init_std=1.0, noise=noise,
        iterations=iterations, seed=0,
    )
    mppi = MPPI(cfg, roll, dtype=torch.float64)
    zero = torch.zeros(1, dtype=torch.float64)
    mean, info = mppi.optimize((zero, zero))
    assert info["iterations"] == iterations
    return mean[:, 0].numpy()


def test_mppi_mean_converges_to_least_squares_optimum() -> None:
    """Quadratic cost on a linear system: many MPPI iterations at one state reach the analytic optimum.

    gaussian_filtered noise spans all sequences, so the mean approaches the unconstrained
    least-squares optimum a*: relative error ||a - a*|| / ||a*|| < 1e-2 and
    J(a) / J(a*) - 1 < 1e-3 after 200 iterations (measured: 1e-4 and < 1e-6).
    """
    H, gamma = 20, 0.98
    A, b = _lqr_problem(H, gamma)
    a_star = np.linalg.lstsq(A, b, rcond=None)[0]
    a = _run_static("gaussian_filtered", H, gamma, 200)

    def J(x: np.ndarray) -> float:
        return float(np.sum((A @ x - b) ** 2))

    assert np.linalg.norm(a - a_star) / np.linalg.norm(a_star) < 1e-2
    assert J(a) / J(a_star) - 1.0 < 1e-3


def test_halton_mean_converges_to_spline_subspace_optimum() -> None:
    """halton_bspline noise only spans mean + (H, K) spline basis: the mean reaches the optimum in it.

    The constrained optimum a_B = B c* (c* by least squares over the optimizer's own normalised
    basis) differs from the unconstrained one here by ~18 % (a sharp start the 7 knots can't
    follow); after 300 iterations MPPI is within 1e-2 relative of a_B (measured: < 1e-5).
    """
    H, gamma = 20, 0.98
    A, b = _lqr_problem(H, gamma)
    basis = HaltonBSplineNoise(2, H, 1).basis.numpy()  # (H, K)
    a_sub = basis @ np.linalg.lstsq(A @ basis, b, rcond=None)[0]
    a_star = np.linalg.lstsq(A, b, rcond=None)[0]
    assert np.linalg.norm(a_sub - a_star) / np.linalg.norm(a_star) > 0.05  # the subspace matters
    a = _run_static("halton_bspline", H, gamma, 300)
    assert np.linalg.norm(a - a_sub) / np.linalg.norm(a_sub) < 1e-2


def test_update_follows_the_mppi_formulas() -> None:
    """One iteration: discounted J, softmax(-(J - min J)/β), mean and covariance step, recomputed here."""
    torch.manual_seed(0)
    rec = Recorder(DoubleIntegrator((0.3, 0.1, -0.2), dtype=torch.float64))
    cfg = MPPIConfig(
        num_particles=64, horizon=8, gamma=0.9, beta=0.5, step_size_mean=0.7, step_size_cov=0.4,
        init_std=(0.2, 0.3, 0.4), noise="gaussian_filtered", seed=5,
    )
    mppi = MPPI(cfg, rec, dtype=torch.float64)
    mean0 = torch.randn(8, 3, dtype=torch.float64)
    mppi.set_mean(mean0)
    var0 = mppi.std.square().clone()
    zero = torch.zeros(3, dtype=torch.float64)
    mean, info = mppi.optimize((zero, zero))
    acts, costs = rec.actions[0], rec.costs[0]
    J = (costs * 0.9 ** torch.arange(8, dtype=torch.float64)).sum(1)
    w = torch.softmax(-(J - J.min()) / 0.5, dim=0)
    assert torch.allclose(mean, 0.3 * mean0 + 0.7 * torch.einsum("n,nhu->hu", w, acts))
    var_new = torch.einsum("n,nhu->u", w, (acts - mean0).square()) / 8
    assert torch.allclose(mppi.std.square(), 0.6 * var0 + 0.4 * var_new)
    assert info["best_cost"] == pytest.approx(float(J.min()))
    assert info["mean_cost"] == pytest.approx(float(J.mean()))
    assert info["ess"] == pytest.approx(float(1.0 / w.square().sum()))
    assert info["entropy"] == pytest.approx(float(-(w * w.log()).sum()))
    assert 1.0 <= info["ess"] <= 64 and info["entropy"] <= math.log(64) + 1e-9
    assert info["elapsed_ms"] > 0.0 and info["num_finite"] == 64
    # particle layout: the mean itself is the last particle, the null particle is all zeros
    assert torch.equal(acts[-1], mean0)
    assert int((acts.abs().sum((1, 2)) == 0).sum()) == cfg.num_null == 1


# --- reproducibility -----------------------------------------------------------------------------


@pytest.mark.parametrize("noise", NOISES)
def test_same_seed_same_actions_different_seed_different(noise: str, device: str) -> None:
    def run(seed: int) -> torch.Tensor:
        roll = DoubleIntegrator((0.4, 0.2), amax=2.0, device=device)
        cfg = MPPIConfig(num_particles=100, horizon=15, init_std=0.5, noise=noise, seed=seed)
        mppi = MPPI(cfg, roll, device=device)
        return torch.stack(closed_loop(mppi, 10, device)[2])

    a, b, c = run(7), run(7), run(8)
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)


@pytest.mark.parametrize("noise", NOISES)
def test_reset_repeats_a_fresh_optimizer(noise: str) -> None:
    roll = DoubleIntegrator((0.4, 0.2), amax=2.0)
    cfg = MPPIConfig(num_particles=100, horizon=15, init_std=0.5, noise=noise, seed=1)
    mppi = MPPI(cfg, roll)
    first = torch.stack(closed_loop(mppi, 8)[2])
    mppi.reset()
    assert torch.equal(torch.stack(closed_loop(mppi, 8)[2]), first)
    mppi.reset(seed=2)
    other = MPPI(MPPIConfig(num_particles=100, horizon=15, init_std=0.5, noise=noise, seed=2), roll)
    assert torch.equal(torch.stack(closed_loop(mppi, 8)[2]), torch.stack(closed_loop(other, 8)[2]))


# --- bounds and null particles -------------------------------------------------------------------


@pytest.mark.parametrize("noise", NOISES)
def test_sampled_actions_respect_bounds(noise: str) -> None:
    lo = torch.tensor([-0.5, 0.1, -2.0])
    hi = torch.tensor([0.2, 0.8, 3.0])
    target = torch.tensor([5.0, -5.0, -10.0])  # outside the box in every dimension
    rec = Recorder(FnRollout(3, lambda a: (a - target).square().sum(-1), (lo, hi)))
    cfg = MPPIConfig(num_particles=200, horizon=10, init_std=0.5, noise=noise, iterations=10, seed=0)
    mppi = MPPI(cfg, rec)
    for _ in range(4):
        mean, _ = mppi.optimize(None)
        mppi.shift()
    allacts = torch.cat(rec.actions)
    assert bool(((allacts >= lo) & (allacts <= hi)).all())
    assert bool(((mean >= lo) & (mean <= hi)).all())
    # The optimum is the target projected onto the box, (0.2, 0.1, -2). A mean at a bound is a
    # weighted mean of clipped samples, so it sits at or inside it. Measured mean |error| over
    # seeds 0..3: gaussian_filtered 0.001-0.008, halton_bspline 0.05-0.10 (its 7-knot splines
    # can't put every step against the bound at once; worst single step 0.7).
    err = (mean - torch.tensor([0.2, 0.1, -2.0])).abs()
    assert float(err.mean()) < (0.15 if noise == "halton_bspline" else 0.02)


@pytest.mark.parametrize("noise", NOISES)
def test_null_particles_find_zero_action(noise: str) -> None:
    """Cost ||a||²: from a mean of 1 the null particles pull it to (near) zero in 3 iterations.

    Measured: |a| <= 0.004 (step 0.98 leaves 2 % of the old mean per iteration, and late
    iterations share weight between the null particle and sampled ones close to zero).
    Without them the mean can only move by the noise's reach each iteration (std 0.1), so
    after 3 iterations it is still far from zero: the null particles are what does it.
    """
    roll = FnRollout(2, lambda a: a.square().sum(-1))

    def run(frac: float) -> torch.Tensor:
        cfg = MPPIConfig(
            num_particles=100, horizon=10, init_std=0.1, beta=0.01, iterations=3,
            null_act_frac=frac, num_best_keep=0, keep_mean=False, noise=noise, seed=0,
        )
        mppi = MPPI(cfg, roll)
        mppi.set_mean(torch.ones(10, 2))
        return mppi.optimize(None)[0]

    assert float(run(0.01).abs().max()) < 0.01
    assert float(run(0.0).abs().min()) > 0.3


def test_invalid_costs_get_no_weight_and_all_invalid_raises() -> None:
    def half_nan(a: torch.Tensor) -> torch.Tensor:
        c = a.square().sum(-1)
        c[: a.shape[0] // 2] = float("nan")
        return c

    cfg = MPPIConfig(num_particles=50, horizon=5, noise="gaussian_filtered", seed=0)
    mppi = MPPI(cfg, FnRollout(1, half_nan))
    mean, info = mppi.optimize(None)
    assert info["num_finite"] == 25 and bool(torch.isfinite(mean).all())

    mppi = MPPI(cfg, FnRollout(1, lambda a: torch.full(a.shape[:2], float("inf"))))
    mppi.set_mean(torch.full((5, 1), 0.3))
    std0 = mppi.std.clone()
    with pytest.raises(InputError, match="no particle a finite cost"):
        mppi.optimize(None)
    assert torch.equal(mppi.mean, torch.full((5, 1), 0.3)) and torch.equal(mppi.std, std0)

    mppi = MPPI(cfg, FnRollout(1, lambda a: a.sum(-1).sum(-1)))
    with pytest.raises(InputError, match="expected"):
        mppi.optimize(None)


# --- shift ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("fill", ["repeat", "zero"])
def test_shift_semantics(fill: str) -> None:
    H = 6
    lo, hi = torch.tensor([0.5, -1.0]), torch.tensor([10.0, 1.0])  # zero is outside dim 0's box
    cfg = MPPIConfig(num_particles=20, horizon=H, shift_fill=fill, num_best_keep=2)
    mppi = MPPI(cfg, FnRollout(2, lambda a: a.square().sum(-1), (lo, hi)))
    seq = torch.stack([torch.arange(1.0, H + 1), -0.1 * torch.arange(1.0, H + 1)], dim=1)
    mppi.set_mean(seq)
    assert torch.equal(mppi.action(), seq[0])
    mppi.shift()
    assert torch.equal(mppi.mean[:-1], seq[1:])
    assert torch.equal(mppi.action(), seq[1])
    last = seq[-1] if fill == "repeat" else torch.tensor([0.5, 0.0])  # zero, clamped to the box
    assert torch.equal(mppi.mean[-1], last)
    mppi.shift(2)
    assert torch.equal(mppi.mean[:3], seq[3:])
    assert torch.equal(mppi.mean[3:], last.expand(3, 2))
    mppi.shift(H + 4)
    assert torch.equal(mppi.mean, last.expand(H, 2))
    # the action is a copy: changing it leaves the policy alone
    a = mppi.action()
    a += 100.0
    assert torch.equal(mppi.mean[0], last)
    # kept best sequences shift with the mean
    mppi.optimize(None)
    kept = mppi.kept.clone()
    mppi.shift()
    assert torch.equal(mppi.kept[:, :-1], kept[:, 1:])


# --- noise ---------------------------------------------------------------------------------------


def _mean_abs_step(n: torch.Tensor) -> float:
    return float((n[:, 1:] - n[:, :-1]).abs().mean())


def test_noise_shapes_std_and_smoothness() -> None:
    M, H, nu = 500, 30, 7
    halton = HaltonBSplineNoise(M, H, nu, seed=0).sample()
    white = FilteredGaussianNoise(4000, H, nu, filter_coeff=0.0, seed=0).sample()
    ar = FilteredGaussianNoise(4000, H, nu, filter_coeff=0.8, seed=0).sample()
    assert halton.shape == (M, H, nu) and white.shape == ar.shape == (4000, H, nu)
    for n in (halton, white, ar):
        std = n.std(dim=0)  # per step and action dimension
        assert float((std - 1.0).abs().max()) < 0.1, float((std - 1.0).abs().max())
        assert float(n.mean(dim=0).abs().max()) < 1e-5  # antithetic: exactly zero mean
    iid = _mean_abs_step(white)
    assert iid == pytest.approx(2.0 / math.sqrt(math.pi), rel=0.05)  # E|Δ| of iid N(0,1)
    assert _mean_abs_step(halton) < 0.3 * iid  # measured 0.19
    # AR(1): E|Δ| = sqrt(2 (1 - α)) · sqrt(2 / π)
    assert _mean_abs_step(ar) == pytest.approx(math.sqrt(0.4) * math.sqrt(2 / math.pi), rel=0.05)


def test_noise_antithetic_and_fixed() -> None:
    h = HaltonBSplineNoise(11, 9, 2, seed=3)
    n = h.sample()
    assert torch.equal(n[:5], -n[5:10]) and torch.equal(n[10], torch.zeros(9, 2))
    assert torch.equal(h.sample(), n)  # STORM: one fixed set per seed
    h.reseed(4)
    assert not torch.allclose(h.sample(), n)
    g = FilteredGaussianNoise(10, 9, 2, seed=3)
    a, b = g.sample(), g.sample()
    assert torch.equal(a[:5], -a[5:]) and not torch.allclose(a, b)  # fresh every call
    plain = HaltonBSplineNoise(10, 9, 2, antithetic=False, seed=3).sample()
    assert not torch.allclose(plain[:5], -plain[5:])
    assert float(plain.mean(0).abs().max()) < 1e-6  # centred instead


def test_noise_respects_device_and_dtype(device: str) -> None:
    for n in (
        HaltonBSplineNoise(8, 5, 3, device=device, dtype=torch.float64).sample(),
        FilteredGaussianNoise(8, 5, 3, device=device, dtype=torch.float64).sample(),
    ):
        assert n.device.type == torch.device(device).type and n.dtype == torch.float64


# --- configuration -------------------------------------------------------------------------------


def test_config_from_mapping_and_errors(tmp_path: Any) -> None:
    path = tmp_path / "mpc.yaml"
    cfg = MPPIConfig.from_mapping(
        {"num_particles": 64, "horizon": 10, "init_std": [0.1, 0.2], "noise": "gaussian_filtered"}, path
    )
    assert cfg.num_particles == 64 and cfg.init_std == (0.1, 0.2) and cfg.gamma == 0.98
    assert MPPIConfig.from_mapping({"init_std": 0.3}).init_std == 0.3
    cases = [
        ({"gamma": 1.5}, "gamma"),
        ({"noise": "pink"}, "noise"),
        ({"num_particles": 2.5}, "num_particles"),
        ({"init_std": [0.1, -1]}, "init_std[1]"),
        ({"horizon": 10, "hoirzon": 10}, "hoirzon"),
        ({"num_particles": 3, "num_best_keep": 2}, "num_particles"),
        ({"shift_fill": "last"}, "shift_fill"),
    ]
    for data, field in cases:
        with pytest.raises(ConfigError) as err:
            MPPIConfig.from_mapping(data, path, prefix="mpc.")
        assert err.value.field == f"mpc.{field}" and err.value.path == path
        assert str(path) in str(err.value)
    with pytest.raises(ConfigError, match="filter_coeff"):
        MPPIConfig(filter_coeff=1.0)
    with pytest.raises(ConfigError, match="init_std"):  # 3 stds for a 2-D action
        MPPI(MPPIConfig(init_std=(0.1, 0.2, 0.3)), FnRollout(2, lambda a: a.sum(-1)))


def test_the_optimizer_takes_any_rollout_and_refuses_what_is_not_one() -> None:
    """The Rollout protocol is the whole interface: a toy problem and the robot's rollout both pass
    it, and MPPI refuses anything else with a clear error instead of failing mid-step."""
    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.mpc.optimizer import BoundedRollout

    panda_rollout = make_controller("mpc-goal", "cube").rollout
    for r in (DoubleIntegrator((0.0,)), DoubleIntegrator((0.0, 1.0), amax=2.0), panda_rollout):
        assert isinstance(r, Rollout)
        MPPI(MPPIConfig(num_particles=8, horizon=4), r)
    assert isinstance(panda_rollout, BoundedRollout) and not isinstance(DoubleIntegrator((0.0,)), BoundedRollout)

    class NoCost:
        action_dim = 2

    for bad in (object(), NoCost()):
        with pytest.raises(ConfigError, match="is not a Rollout"):
            MPPI(MPPIConfig(num_particles=8, horizon=4), bad)  # type: ignore[arg-type]


def test_bench_optimizer_overhead_subtracts_exactly_the_time_in_the_cost() -> None:
    """With a fake clock that ticks 1 ms per reading, every figure is known exactly: a step with c
    cost calls reads the clock 2c + 1 times after its start (c ms inside the cost), so its overhead
    is c + 1 ms. A bench that did not reset the cost timer per step, did not subtract it, mixed up
    seconds and milliseconds, or timed the warm-up steps would fail here (no wall-clock threshold)."""
    ticks = iter(range(10**9))

    def clock() -> float:
        return next(ticks) * 1e-3

    steps = 6
    r = bench_optimizer_overhead(N=16, H=5, nu=3, steps=steps, warmup=2, clock=clock)
    c = r["cost_calls"]
    assert c >= 1
    assert len(r["step_ms_all"]) == len(r["cost_ms_all"]) == len(r["overhead_ms_all"]) == steps
    for st, co, ov in zip(r["step_ms_all"], r["cost_ms_all"], r["overhead_ms_all"], strict=True):
        assert st == pytest.approx(2 * c + 1) and co == pytest.approx(c) and ov == pytest.approx(c + 1)
        assert ov + co == pytest.approx(st)
    assert r["step_ms"] == pytest.approx(2 * c + 1) and r["cost_ms"] == pytest.approx(c)
    assert r["overhead_ms"] == pytest.approx(c + 1) and r["overhead_p90_ms"] == pytest.approx(c + 1)
    assert (r["N"], r["H"], r["nu"], r["device"], r["steps"]) == (16, 5, 3, "cpu", steps)
    # the real clock: the same bookkeeping (each step's overhead is its step minus its cost)
    r = bench_optimizer_overhead(N=64, H=10, nu=3, steps=5, warmup=1)
    for st, co, ov in zip(r["step_ms_all"], r["cost_ms_all"], r["overhead_ms_all"], strict=True):
        assert 0 < co < st and ov == pytest.approx(st - co)


class ShapedDoubleIntegrator(DoubleIntegrator):
    """The double integrator with a fixed sampling basis M (``noise_basis``)."""

    def __init__(self, basis: torch.Tensor, *args: Any, **kw: Any):
        super().__init__(*args, **kw)
        self.basis = basis
        self.calls = 0

    def noise_basis(self, state: Any) -> torch.Tensor:
        self.calls += 1
        return self.basis


def test_shaped_noise_samples_in_the_rollouts_basis_and_adapts_the_std_there() -> None:
    """a = mean + M (std ⊙ ε): the sampled deviations are M times plain MPPI's with the same noise,
    the std update measures z = M⁻¹ (a - mean), M is asked for once per optimize()."""
    M = torch.tensor([[1.0, 0.5, 0.0], [0.0, 2.0, 0.0], [0.3, 0.0, 0.5]], dtype=torch.float64)
    kw: dict[str, Any] = dict(num_particles=64, horizon=8, gamma=0.9, beta=0.5, step_size_mean=0.7,
                              step_size_cov=0.4, init_std=(0.2, 0.3, 0.4), noise="gaussian_filtered", seed=5,
                              iterations=2)
    plain_rec = Recorder(DoubleIntegrator((0.3, 0.1, -0.2), dtype=torch.float64))
    shaped_roll = ShapedDoubleIntegrator(M, (0.3, 0.1, -0.2), dtype=torch.float64)
    shaped_rec = Recorder(shaped_roll)
    shaped_rec.noise_basis = shaped_roll.noise_basis  # type: ignore[attr-defined]
    plain = MPPI(MPPIConfig(**kw), plain_rec, dtype=torch.float64)
    shaped = MPPI(MPPIConfig(**kw, shaped_noise=True), shaped_rec, dtype=torch.float64)
    zero = torch.zeros(3, dtype=torch.float64)
    var0 = shaped.std.square().clone()
    shaped.optimize((zero, zero))
    plain.optimize((zero, zero))
    assert shaped_roll.calls == 1  # once per optimize, for both iterations
    n = shaped.n_sampled
    dev_plain = plain_rec.actions[0][:n]  # first iteration: mean 0, so these are std ⊙ ε
    dev_shaped = shaped_rec.actions[0][:n]
    assert torch.allclose(dev_shaped, dev_plain @ M.T)
    # the std step of the first iteration, recomputed in the basis' coordinates
    acts, costs = shaped_rec.actions[0], shaped_rec.costs[0]
    J = (costs * 0.9 ** torch.arange(8, dtype=torch.float64)).sum(1)
    w = torch.softmax(-(J - J.min()) / 0.5, dim=0)
    z = acts @ torch.linalg.inv(M).T
    var1 = 0.6 * var0 + 0.4 * torch.einsum("n,nhu->u", w, z.square()) / 8
    mean1 = 0.7 * torch.einsum("n,nhu->hu", w, acts)
    z2 = (shaped_rec.actions[1] - mean1) @ torch.linalg.inv(M).T
    costs2 = shaped_rec.costs[1]
    J2 = (costs2 * 0.9 ** torch.arange(8, dtype=torch.float64)).sum(1)
    w2 = torch.softmax(-(J2 - J2.min()) / 0.5, dim=0)
    var2 = 0.6 * var1 + 0.4 * torch.einsum("n,nhu->u", w2, z2.square()) / 8
    assert torch.allclose(shaped.std.square(), var2)
    assert not torch.allclose(plain.std.square(), var2)  # plain MPPI measures joint coordinates


def test_shaped_noise_needs_a_rollout_with_a_basis_and_checks_its_shape() -> None:
    cfg = MPPIConfig(num_particles=16, horizon=4, shaped_noise=True)
    with pytest.raises(ConfigError, match="noise_basis"):
        MPPI(cfg, DoubleIntegrator((0.1, 0.2)))
    bad = ShapedDoubleIntegrator(torch.eye(3), (0.1, 0.2))
    mppi = MPPI(cfg, bad)
    zero = torch.zeros(2)
    with pytest.raises(InputError, match="noise_basis returned shape"):
        mppi.optimize((zero, zero))


class GuidedDoubleIntegrator(DoubleIntegrator):
    """The double integrator proposing fixed guide sequences (``guide_actions``), counting calls."""

    def __init__(self, guides: torch.Tensor, *args: Any, **kw: Any):
        super().__init__(*args, **kw)
        self.guides = guides
        self.calls = 0

    def guide_actions(self, state: Any, n: int) -> torch.Tensor:
        self.calls += 1
        return self.guides[:n]


def test_guide_particles_are_evaluated_every_iteration_and_can_win() -> None:
    """A cost whose optimum (a = 2 at every step) lies 20 std from the mean: the guide proposing it
    is in the particle set of both iterations (asked once per optimize), clamped to the bounds, and
    the mean lands on it; without the guide the mean cannot get near it in one call."""
    target = torch.full((6, 2), 2.0)
    roll = FnRollout(2, lambda a: (a - target).square().sum(-1) * 100.0)
    guides = torch.stack([target, torch.full((6, 2), 9.0)])  # the second is clamped to the bound 3

    class Guided(FnRollout):
        calls = 0

        def guide_actions(self, state: Any, n: int) -> torch.Tensor:
            Guided.calls += 1
            return guides[:n].clone()

    bounds = (torch.full((2,), -3.0), torch.full((2,), 3.0))
    kw: dict[str, Any] = dict(num_particles=32, horizon=6, init_std=0.1, beta=0.01, iterations=2, seed=0,
                              step_size_mean=1.0)
    guided = Guided(2, roll.fn, bounds)
    rec = Recorder(guided)
    rec.guide_actions = guided.guide_actions  # type: ignore[attr-defined]
    mppi = MPPI(MPPIConfig(**kw, guide_particles=2), rec)
    mean, _ = mppi.optimize(None)
    assert Guided.calls == 1 and len(rec.actions) == 2
    for acts in rec.actions:
        got = acts[mppi._sl_guide]
        assert torch.equal(got[0], target) and torch.equal(got[1], torch.full((6, 2), 3.0))
    assert float((mean - target).abs().max()) < 1e-3
    plain = MPPI(MPPIConfig(**kw), FnRollout(2, roll.fn, bounds))
    assert float((plain.optimize(None)[0] - target).abs().min()) > 1.0
    assert MPPIConfig(**kw, guide_particles=2).num_sampled == MPPIConfig(**kw).num_sampled - 2


def test_guide_particles_need_a_rollout_with_guides_and_check_their_shape(tmp_path: Any) -> None:
    cfg = MPPIConfig(num_particles=16, horizon=4, guide_particles=2)
    with pytest.raises(ConfigError, match="guide_actions"):
        MPPI(cfg, DoubleIntegrator((0.1, 0.2)))
    zero = torch.zeros(2)
    mppi = MPPI(cfg, GuidedDoubleIntegrator(torch.zeros(2, 5, 2), (0.1, 0.2)))  # H 5, not 4
    with pytest.raises(InputError, match="guide_actions returned shape"):
        mppi.optimize((zero, zero))
    for bad in (-1, True, 1.5):
        with pytest.raises(ConfigError, match="guide_particles"):
            MPPIConfig(num_particles=16, horizon=4, guide_particles=bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="2 guide"):
        MPPIConfig(num_particles=4, horizon=4, guide_particles=2)
    with pytest.raises(ConfigError, match=r"mppi\.guide_particles"):
        MPPIConfig.from_mapping({"guide_particles": -2}, path=tmp_path / "c.yaml", prefix="mppi.")


class SlowRollout(DoubleIntegrator):
    """A double integrator whose cost takes at least ``delay`` seconds (a stand-in for a slow CPU)."""

    def __init__(self, delay: float):
        super().__init__((0.5,))
        self.delay = delay
        self.calls = 0

    def cost(self, state: tuple[torch.Tensor, torch.Tensor], actions: torch.Tensor) -> torch.Tensor:
        self.calls += 1
        time.sleep(self.delay)
        return super().cost(state, actions)


def test_deadline_skips_the_iterations_that_would_end_after_it() -> None:
    """``optimize(state, deadline)``: an iteration after the first runs only if, at the duration of
    the one before, it ends by the deadline; the first always runs; the mean is then exactly that
    of an optimizer configured with the iterations that ran; inf (the default) runs them all."""
    cfg = MPPIConfig(num_particles=50, horizon=8, init_std=1.0, iterations=4, seed=3)
    zero = torch.zeros(1)

    def run(deadline: float | None, iterations: int = 4) -> tuple[torch.Tensor, float, int]:
        roll = SlowRollout(0.03)
        mppi = MPPI(dataclasses.replace(cfg, iterations=iterations), roll)
        if deadline is None:
            mean, info = mppi.optimize((zero, zero))
        else:
            mean, info = mppi.optimize((zero, zero), deadline=time.perf_counter() + deadline)
        assert roll.calls == info["iterations"]
        return mean, info["iterations"], roll.calls

    one, n, _ = run(None, iterations=1)
    for deadline in (-1.0, 0.0, 0.045):  # past, now, or less than two 30 ms iterations away
        mean, n, _ = run(deadline)
        assert n == 1 and torch.equal(mean, one), deadline
    every, n, _ = run(None)
    assert n == 4
    mean, n, _ = run(60.0)  # ample
    assert n == 4 and torch.equal(mean, every)
    assert not torch.equal(every, one)
