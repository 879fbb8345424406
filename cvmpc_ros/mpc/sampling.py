"""Noise for sampling MPC: unit-variance perturbations of action sequences.

Shapes: ``M`` sampled particles, ``H`` horizon steps, ``nu`` action dimensions. Every sampler
returns standard-normal-*marginal* noise of shape ``(M, H, nu)`` (mean 0, std 1 at every step and
action dimension); the optimizer scales it by its per-dimension standard deviation.

Two kinds:

* :class:`HaltonBSplineNoise` (STORM's "halton-knot" samples): ``K`` knots per action dimension
  drawn from a scrambled Halton sequence, mapped to a standard normal by
  ``sqrt(2) * erfinv(2u - 1)``, and interpolated to ``H`` steps by a clamped, uniform B-spline of
  degree ``p`` with the knots as its control points. The B-spline weights of each step are
  rescaled so that the step's marginal variance is exactly 1. The set is drawn **once** (at
  construction, or when re-seeded) and reused by every call, as STORM does with fixed samples.
* :class:`FilteredGaussianNoise`: i.i.d. standard normal noise smoothed along the horizon by a
  first-order (AR(1)) filter ``n_h = α n_{h-1} + sqrt(1 - α²) e_h``, ``n_0 = e_0``: stationary,
  unit marginal variance, correlation ``α^|Δh|``. Fresh noise every call.

Both are antithetic by default (pairs ``±ε``; see :class:`HaltonBSplineNoise` for why).

Both precompute a linear map on the given device so that a call is one random draw (or none)
plus one small batched matmul; nothing in :meth:`sample` branches on configuration.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import torch


class NoiseSampler(Protocol):
    """A source of ``(M, H, nu)`` unit-marginal-variance noise on a fixed device/dtype."""

    num_samples: int  #: M
    horizon: int  #: H
    action_dim: int  #: nu

    def sample(self) -> torch.Tensor:
        """``(M, H, nu)`` noise; may be a tensor the sampler owns (do not modify it in place)."""
        ...

    def reseed(self, seed: int) -> None:
        """Restart the sampler's random stream from ``seed`` (reproducible)."""
        ...


def first_primes(n: int) -> list[int]:
    """The first ``n`` prime numbers (the Halton bases)."""
    primes: list[int] = []
    k = 2
    while len(primes) < n:
        if all(k % p for p in primes if p * p <= k):
            primes.append(k)
        k += 1
    return primes


def scrambled_halton(num_points: int, dim: int, generator: torch.Generator) -> torch.Tensor:
    """``(num_points, dim)`` float64 points of a randomly digit-permuted Halton sequence in (0, 1).

    Dimension ``j`` uses the ``j``-th prime ``b``; point ``i`` (counting from 1) has base-``b``
    digits ``d_0, d_1, ...`` of ``i``, and its coordinate is ``Σ_k σ_{j,k}(d_k) b^-(k+1)`` with an
    independent random permutation ``σ_{j,k}`` of ``{0..b-1}`` per dimension and digit (drawn from
    ``generator``). The permutations remove the strong correlation between the high-prime
    dimensions of the plain Halton sequence (needed here: ``dim = K·nu`` is ~50 for a 7-DoF arm)
    and make the set depend on the seed. Enough digits are used for a resolution below 1e-9;
    half the last digit's weight is added so no point is exactly 0 or 1.
    """
    if num_points < 1 or dim < 1:
        raise ValueError(f"need num_points >= 1 and dim >= 1, got {num_points}, {dim}")
    idx0 = torch.arange(1, num_points + 1, dtype=torch.int64)
    out = torch.empty(num_points, dim, dtype=torch.float64)
    for j, b in enumerate(first_primes(dim)):
        # digits: enough to tell the points apart and for a 1e-9 resolution
        ndig = math.ceil(max(math.log(num_points + 1), 9 * math.log(10)) / math.log(b))
        idx = idx0.clone()
        u = torch.zeros(num_points, dtype=torch.float64)
        scale = 1.0
        for _ in range(ndig):
            scale /= b
            perm = torch.randperm(b, generator=generator)
            u += perm[idx % b].to(torch.float64) * scale
            idx = idx // b
        out[:, j] = u + 0.5 * scale
    return out


def bspline_basis(num_ctrl: int, degree: int, num_eval: int) -> torch.Tensor:
    """``(num_eval, num_ctrl)`` float64 basis of a clamped, uniform B-spline (Cox–de Boor).

    The curve ``c(t) = Σ_k B_k(t) P_k`` is evaluated at ``num_eval`` equally spaced parameters
    from start to end; being clamped it starts at ``P_0`` and ends at ``P_{K-1}``. Rows sum to 1.
    """
    if not 1 <= degree < num_ctrl:
        raise ValueError(f"need 1 <= degree < num_ctrl, got degree {degree}, num_ctrl {num_ctrl}")
    n_inner = num_ctrl - degree  # number of knot spans
    knots = [0.0] * degree + [i / n_inner for i in range(n_inner + 1)] + [1.0] * degree
    t = torch.linspace(0.0, 1.0, num_eval, dtype=torch.float64)  # num_eval = 1: t = [0]
    # degree-0 basis on half-open spans; the last non-empty span also takes t = 1
    nb0 = len(knots) - 1
    basis = torch.zeros(num_eval, nb0, dtype=torch.float64)
    for i in range(nb0):
        lo, hi = knots[i], knots[i + 1]
        if hi > lo:
            inside = (t >= lo) & ((t < hi) | ((hi == 1.0) & (t == 1.0)))
            basis[:, i] = inside.to(torch.float64)
    for p in range(1, degree + 1):
        nb = nb0 - p
        nxt = torch.zeros(num_eval, nb, dtype=torch.float64)
        for i in range(nb):
            d1 = knots[i + p] - knots[i]
            d2 = knots[i + p + 1] - knots[i + 1]
            if d1 > 0:
                nxt[:, i] += (t - knots[i]) / d1 * basis[:, i]
            if d2 > 0:
                nxt[:, i] += (knots[i + p + 1] - t) / d2 * basis[:, i + 1]
        basis = nxt
    return basis


class HaltonBSplineNoise:
    """STORM-style fixed noise: scrambled-Halton Gaussian knots, B-spline interpolated to H steps.

    Args:
        num_samples: M, particles of noise.
        horizon: H, steps.
        action_dim: nu.
        num_knots: K control points per action dimension (STORM: 7); clipped to ``H``.
        degree: B-spline degree (STORM: 2); clipped to ``K - 1``.
        seed: seeds the Halton scrambling.
        device, dtype: where the noise lives.

    ``antithetic`` (default; not in STORM): the set is ``M/2`` Halton draws and their negatives.
    A *fixed* set matters: MPPI moves the mean by ``std · Σ_n w_n ε_n``, and the weights are
    dominated by the curvature term ``εᵀQε`` of the cost, so an asymmetric set has a biased fixed
    point (measured on the 2-D double integrator of the tests, 150 steps, seeds 0–9: a centred
    non-antithetic set leaves it at rest 0.8–6 cm off its target; antithetic: ≤ 0.06 cm). With pairs
    ``±ε`` the curvature term is equal within each pair and, for a quadratic cost, the optimum is
    an exact fixed point. Without it the set is centred (its mean over particles subtracted).

    The noise spans only the ``K·nu``-dimensional space of splines: smooth by construction,
    but a mean updated from it can only move within that space (plus the null / kept particles).
    """

    def __init__(
        self,
        num_samples: int,
        horizon: int,
        action_dim: int,
        *,
        num_knots: int = 7,
        degree: int = 2,
        antithetic: bool = True,
        seed: int = 0,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ):
        self.num_samples = num_samples
        self.horizon = horizon
        self.action_dim = action_dim
        self.antithetic = antithetic
        self.num_knots = max(2, min(num_knots, horizon)) if horizon > 1 else 1
        self.degree = min(degree, self.num_knots - 1)
        self.device = torch.device(device)
        self.dtype = dtype
        if self.num_knots == 1:
            basis = torch.ones(horizon, 1, dtype=torch.float64)
        else:
            basis = bspline_basis(self.num_knots, max(self.degree, 1), horizon)
        # unit marginal variance per step for i.i.d. unit knots: divide each row by its 2-norm
        self.basis = basis / basis.norm(dim=1, keepdim=True)  # (H, K) float64, CPU
        self._noise = torch.empty(0)
        self.reseed(seed)

    def reseed(self, seed: int) -> None:
        g = torch.Generator(device="cpu")
        g.manual_seed(int(seed))
        m = self.num_samples // 2 if self.antithetic else self.num_samples
        z = torch.zeros(self.num_samples, self.num_knots, self.action_dim, dtype=torch.float64)
        if m > 0:
            u = scrambled_halton(m, self.num_knots * self.action_dim, g)
            zm = math.sqrt(2.0) * torch.erfinv(2.0 * u - 1.0)  # (m, K*nu) standard normal
            zm = zm.reshape(m, self.num_knots, self.action_dim)
            if self.antithetic:
                z[:m], z[m : 2 * m] = zm, -zm  # odd M: the last particle stays 0 (the mean)
            else:
                z = zm - zm.mean(dim=0, keepdim=True)  # exactly zero-mean set
        noise = torch.einsum("hk,mku->mhu", self.basis, z)
        self._noise = noise.to(device=self.device, dtype=self.dtype).contiguous()

    def sample(self) -> torch.Tensor:
        return self._noise


class FilteredGaussianNoise:
    """Fresh i.i.d. Gaussian noise per call, smoothed by a unit-variance first-order filter.

    With ``antithetic`` (default) a call draws ``M/2`` sequences and returns them with their
    negatives (odd ``M``: plus one zero sequence); see :class:`HaltonBSplineNoise`.

    Args:
        num_samples, horizon, action_dim: M, H, nu.
        filter_coeff: α in [0, 1): 0 gives white noise; correlation between steps ``h`` and
            ``h + k`` is ``α^k``.
        seed: seeds the generator (on ``device``).
    """

    def __init__(
        self,
        num_samples: int,
        horizon: int,
        action_dim: int,
        *,
        filter_coeff: float = 0.5,
        antithetic: bool = True,
        seed: int = 0,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ):
        if not 0.0 <= filter_coeff < 1.0:
            raise ValueError(f"filter_coeff must be in [0, 1), got {filter_coeff}")
        self.num_samples = num_samples
        self.horizon = horizon
        self.action_dim = action_dim
        self.filter_coeff = filter_coeff
        self.antithetic = antithetic
        self._half = num_samples // 2 if antithetic else num_samples
        self._odd = num_samples - 2 * self._half if antithetic else 0
        self._complete: Callable[[torch.Tensor], torch.Tensor] = self._mirror if antithetic else _identity
        self.device = torch.device(device)
        self.dtype = dtype
        a = filter_coeff
        h = torch.arange(horizon, dtype=torch.float64)
        lag = h[:, None] - h[None, :]
        gain = torch.full((horizon,), math.sqrt(1.0 - a * a), dtype=torch.float64)
        gain[0] = 1.0
        filt = torch.where(lag >= 0, a ** lag.clamp(min=0) * gain[None, :], torch.zeros(()))
        filt[lag < 0] = 0.0
        self.filter = filt.to(device=self.device, dtype=dtype)  # (H, H) lower triangular
        self._zeros = torch.zeros(self._odd, horizon, action_dim, device=self.device, dtype=dtype)
        self._gen = torch.Generator(device=self.device)
        self.reseed(seed)

    def reseed(self, seed: int) -> None:
        self._gen.manual_seed(int(seed))

    def sample(self) -> torch.Tensor:
        e = torch.randn(
            self._half, self.horizon, self.action_dim,
            generator=self._gen, device=self.device, dtype=self.dtype,
        )
        n = torch.matmul(self.filter, e)  # (H, H) @ (m, H, nu) -> (m, H, nu)
        return self._complete(n)

    def _mirror(self, n: torch.Tensor) -> torch.Tensor:
        return torch.cat([n, -n, self._zeros], dim=0)


def _identity(x: torch.Tensor) -> torch.Tensor:
    return x
