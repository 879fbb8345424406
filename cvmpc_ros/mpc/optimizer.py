"""A generic STORM-style sampling MPC optimizer: MPPI over a Gaussian policy on action sequences.

It knows nothing about robots: a :class:`Rollout` turns ``(state, actions)`` into per-step costs,
and the optimizer only samples action sequences, weighs them and updates its policy.

Shapes: ``N`` particles, ``H`` horizon steps, ``nu`` action dimensions. The policy is a Gaussian
``a_{h,u} ~ N(mean_{h,u}, std_u²)``: a mean sequence ``(H, nu)`` and a diagonal, per-action-
dimension standard deviation ``(nu,)`` shared by all steps (STORM's ``diag_AxA``), in action units.

One iteration (``MPPIConfig.iterations`` per :meth:`MPPI.optimize`):

1. particles = ``[mean + std ⊙ noise  (N - n_null - n_guide - n_keep - n_mean),``
   ``zero sequences (n_null), the rollout's guides (n_guide), previous best sequences (n_keep),``
   ``the mean itself (n_mean)]``, clamped to the rollout's action bounds (the guides, with
   ``guide_particles``, come from :class:`GuidedRollout` once per :meth:`MPPI.optimize`);
2. total cost ``J_n = Σ_h γ^h c_{n,h}`` from the rollout's per-step costs ``c`` (N, H);
3. weights ``w_n = softmax(-(J_n - min J) / β)``;
4. ``mean ← (1 - s_μ)·mean + s_μ·Σ_n w_n a_n``; if ``s_Σ > 0`` also
   ``std² ← (1 - s_Σ)·std² + s_Σ·mean_h Σ_n w_n (a_n - mean_old)²`` (floored at ``min_std``);
5. the ``n_keep`` lowest-cost particles are kept for the next iteration.

With ``shaped_noise`` the rollout chooses the sampling coordinates (:class:`ShapedRollout`): step 1
draws ``mean + M(state) (std ⊙ noise)`` and step 4 measures the std of ``M⁻¹ (a - mean_old)``.

Between control steps call :meth:`MPPI.shift` (warm start) and then :meth:`MPPI.optimize` again.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import torch

from cvmpc_ros.errors import ConfigError, InputError
from cvmpc_ros.mpc.sampling import FilteredGaussianNoise, HaltonBSplineNoise, NoiseSampler
from cvmpc_ros.yamlio import Fields

NOISE_KINDS = ("halton_bspline", "gaussian_filtered")
SHIFT_FILLS = ("repeat", "zero")


@runtime_checkable
class Rollout(Protocol):
    """What the optimizer needs from a problem (cuRobo-style rollout).

    ``action_dim`` is nu. ``cost(state, actions)`` gets ``actions`` of shape ``(N, H, nu)`` on the
    optimizer's device/dtype and returns per-step costs ``(N, H)`` (any non-negative or signed
    scale; a terminal cost belongs in the last step). ``state`` is passed through untouched.
    The ``actions`` tensor is the optimizer's buffer: the rollout must not modify it nor keep it
    beyond the call. Non-finite costs mark a particle as invalid (weight 0).

    Optionally the rollout has ``action_bounds``: a pair ``(lower, upper)`` of ``(nu,)`` tensors
    (action units) that every sampled action is clamped to; see :class:`BoundedRollout`.
    """

    action_dim: int

    def cost(self, state: Any, actions: torch.Tensor) -> torch.Tensor: ...


@runtime_checkable
class BoundedRollout(Rollout, Protocol):
    """A :class:`Rollout` whose sampled actions are clamped to ``action_bounds = (lower, upper)``."""

    action_bounds: tuple[torch.Tensor, torch.Tensor]


@runtime_checkable
class ShapedRollout(Rollout, Protocol):
    """A :class:`Rollout` that shapes the sampling noise (``MPPIConfig.shaped_noise``).

    ``noise_basis(state)`` returns an invertible ``(nu, nu)`` matrix M (device/dtype of the
    optimizer): the sampled sequences are ``mean + (std ⊙ ε) Mᵀ``, so the std (and its
    adaptation) lives in the basis' coordinates z = M⁻¹ (a - mean). M = I is plain MPPI. Called
    once per :meth:`MPPI.optimize`.
    """

    def noise_basis(self, state: Any) -> torch.Tensor: ...


@runtime_checkable
class GuidedRollout(Rollout, Protocol):
    """A :class:`Rollout` that proposes particles of its own (``MPPIConfig.guide_particles``).

    ``guide_actions(state, n)`` returns ``n`` action sequences ``(n, H, nu)`` (device/dtype of the
    optimizer) that are evaluated beside the sampled ones in every iteration of the call — e.g. a
    problem's known good manoeuvre (a braking sequence) that the Gaussian around the mean rarely
    draws. Called once per :meth:`MPPI.optimize`; the sequences are clamped to the bounds.
    """

    def guide_actions(self, state: Any, n: int) -> torch.Tensor: ...


@dataclass(frozen=True)
class MPPIConfig:
    """Settings of :class:`MPPI` (defaults: STORM's Franka settings where it has one)."""

    num_particles: int = 500  #: N, action sequences evaluated per iteration (incl. null/kept ones)
    horizon: int = 30  #: H, steps of the action sequence (the rollout decides each step's dt)
    gamma: float = 0.98  #: discount γ in (0, 1] per horizon step; J = Σ_h γ^h c_h
    beta: float = 1.0  #: temperature β (cost units) of the weights exp(-(J - min J) / β)
    step_size_mean: float = 0.98  #: s_μ in (0, 1]: mean ← (1 - s_μ) mean + s_μ Σ w a
    step_size_cov: float = 0.0  #: s_Σ in [0, 1]: 0 keeps the std fixed at init_std (STORM)
    init_std: float | tuple[float, ...] = 0.0707  #: action units; scalar or one per action dim
    #: (STORM Franka: variance 0.005 per joint). Also the std after reset().
    min_std: float = 1e-4  #: action units; floor of the std when step_size_cov > 0
    noise: str = "halton_bspline"  #: 'halton_bspline' (fixed STORM knots) or 'gaussian_filtered'
    num_knots: int = 7  #: halton_bspline: B-spline control points per action dimension
    spline_degree: int = 2  #: halton_bspline: B-spline degree
    filter_coeff: float = 0.5  #: gaussian_filtered: AR(1) coefficient α in [0, 1)
    antithetic: bool = True  #: noise in ±ε pairs (not STORM; removes the fixed-set bias)
    null_act_frac: float = 0.01  #: fraction of N that are all-zero sequences (≥ 1 if > 0)
    num_best_keep: int = 1  #: lowest-cost sequences of the last iteration re-evaluated as particles
    keep_mean: bool = True  #: also evaluate the current mean sequence itself as a particle
    #: particles proposed by the rollout (:class:`GuidedRollout`), re-proposed every optimize() call
    guide_particles: int = 0
    iterations: int = 1  #: MPPI iterations per optimize() call (per control step)
    shift_fill: str = "repeat"  #: shift(): new last step repeats the last action, or 'zero'
    #: sample in the rollout's basis: a = mean + M(state) (std ⊙ ε), M = rollout.noise_basis(state)
    #: (nu, nu) invertible, std in the basis' units (see :class:`ShapedRollout`)
    shaped_noise: bool = False
    seed: int = 0  #: seeds the noise (Halton scrambling / Gaussian generator)

    def __post_init__(self) -> None:
        self.validate()

    # --- validation -------------------------------------------------------------------------
    def validate(self, path: str | Path | None = None, prefix: str = "") -> None:
        """Raise :class:`ConfigError` naming the first invalid field (``prefix + name``, ``path``)."""

        def bad(field: str, msg: str) -> ConfigError:
            return ConfigError(msg, path=path, field=prefix + field)

        for name in ("num_particles", "horizon", "iterations", "num_knots", "spline_degree"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise bad(name, f"must be an integer >= 1, got {v!r}")
        for name in ("num_best_keep", "guide_particles"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise bad(name, f"must be an integer >= 0, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise bad("seed", f"must be an integer, got {self.seed!r}")

        def num(name: str) -> float:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise bad(name, f"must be a finite number, got {v!r}")
            return float(v)

        if not 0.0 < num("gamma") <= 1.0:
            raise bad("gamma", f"must be in (0, 1], got {self.gamma}")
        if not num("beta") > 0.0:
            raise bad("beta", f"must be > 0, got {self.beta}")
        if not 0.0 < num("step_size_mean") <= 1.0:
            raise bad("step_size_mean", f"must be in (0, 1], got {self.step_size_mean}")
        if not 0.0 <= num("step_size_cov") <= 1.0:
            raise bad("step_size_cov", f"must be in [0, 1], got {self.step_size_cov}")
        if not num("min_std") > 0.0:
            raise bad("min_std", f"must be > 0, got {self.min_std}")
        if not 0.0 <= num("filter_coeff") < 1.0:
            raise bad("filter_coeff", f"must be in [0, 1), got {self.filter_coeff}")
        if not 0.0 <= num("null_act_frac") < 1.0:
            raise bad("null_act_frac", f"must be in [0, 1), got {self.null_act_frac}")
        stds = self.init_std if isinstance(self.init_std, tuple) else (self.init_std,)
        if len(stds) == 0:
            raise bad("init_std", "must not be empty")
        for i, s in enumerate(stds):
            if isinstance(s, bool) or not isinstance(s, (int, float)) or not (math.isfinite(s) and s > 0):
                raise bad("init_std", f"entry {i} must be a finite number > 0, got {s!r}")
        if self.min_std > min(stds):  # a floor above the start: reset() would undercut it
            raise bad("min_std", f"must be <= init_std {min(stds)} (the std's floor), got {self.min_std}")
        if self.noise not in NOISE_KINDS:
            raise bad("noise", f"'{self.noise}' is not one of {', '.join(NOISE_KINDS)}")
        if self.shift_fill not in SHIFT_FILLS:
            raise bad("shift_fill", f"'{self.shift_fill}' is not one of {', '.join(SHIFT_FILLS)}")
        for name in ("keep_mean", "antithetic", "shaped_noise"):
            if not isinstance(getattr(self, name), bool):
                raise bad(name, f"must be true/false, got {getattr(self, name)!r}")
        if self.num_sampled < 1:
            raise bad(
                "num_particles",
                f"{self.num_particles} particles leave none to sample after {self.num_null} null, "
                f"{self.num_best_keep} kept, {self.guide_particles} guide and {int(self.keep_mean)} mean particles",
            )

    # --- derived counts ---------------------------------------------------------------------
    @property
    def num_null(self) -> int:
        """Particles that are all-zero sequences: round(null_act_frac·N), at least 1 if frac > 0."""
        if self.null_act_frac <= 0.0:
            return 0
        return max(1, round(self.null_act_frac * self.num_particles))

    @property
    def num_sampled(self) -> int:
        """Particles drawn as mean + noise."""
        return (self.num_particles - self.num_null - self.num_best_keep - self.guide_particles
                - int(self.keep_mean))

    # --- YAML -------------------------------------------------------------------------------
    @classmethod
    def from_mapping(
        cls, data: Mapping[str, Any], path: str | Path | None = None, prefix: str = ""
    ) -> MPPIConfig:
        """Build from a YAML mapping; absent fields take the defaults, unknown fields are errors.

        Every error is a :class:`ConfigError` naming ``prefix + field`` and ``path``.
        """
        f = Fields(data, path, prefix)
        known = {fl.name for fl in fields(cls)}
        for key in data:
            if key not in known:
                raise ConfigError(
                    f"unknown field; known: {', '.join(sorted(known))}", path=path, field=f"{prefix}{key}"
                )
        d = cls()
        init_std: float | tuple[float, ...]
        if f.has("init_std") and not isinstance(f.raw("init_std"), (int, float)):
            init_std = f.floats("init_std", gt=0.0)
        else:
            init_std = f.float("init_std", d.init_std, gt=0.0)
        kw: dict[str, Any] = dict(
            num_particles=f.int("num_particles", d.num_particles, ge=1),
            horizon=f.int("horizon", d.horizon, ge=1),
            gamma=f.float("gamma", d.gamma, gt=0.0, le=1.0),
            beta=f.float("beta", d.beta, gt=0.0),
            step_size_mean=f.float("step_size_mean", d.step_size_mean, gt=0.0, le=1.0),
            step_size_cov=f.float("step_size_cov", d.step_size_cov, ge=0.0, le=1.0),
            init_std=init_std,
            min_std=f.float("min_std", d.min_std, gt=0.0),
            noise=f.str("noise", d.noise, choices=NOISE_KINDS),
            num_knots=f.int("num_knots", d.num_knots, ge=1),
            spline_degree=f.int("spline_degree", d.spline_degree, ge=1),
            filter_coeff=f.float("filter_coeff", d.filter_coeff, ge=0.0),
            antithetic=f.bool("antithetic", d.antithetic),
            null_act_frac=f.float("null_act_frac", d.null_act_frac, ge=0.0),
            num_best_keep=f.int("num_best_keep", d.num_best_keep, ge=0),
            keep_mean=f.bool("keep_mean", d.keep_mean),
            guide_particles=f.int("guide_particles", d.guide_particles, ge=0),
            iterations=f.int("iterations", d.iterations, ge=1),
            shift_fill=f.str("shift_fill", d.shift_fill, choices=SHIFT_FILLS),
            shaped_noise=f.bool("shaped_noise", d.shaped_noise),
            seed=f.int("seed", d.seed),
        )
        cfg = object.__new__(cls)  # validate with the file path in the errors
        for k, v in kw.items():
            object.__setattr__(cfg, k, v)
        cfg.validate(path, prefix)
        return cfg


def _as_float_tensor(x: Any, nu: int, name: str, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    t = torch.as_tensor(x, device=device, dtype=dtype).reshape(-1)
    if t.numel() == 1:
        t = t.expand(nu).clone()
    if t.numel() != nu:
        raise ConfigError(
            f"expected 1 or {nu} values (one per action dimension), got {t.numel()}", field=name
        )
    return t


class MPPI:
    """MPPI with a Gaussian policy over ``(H, nu)`` action sequences (STORM's OLGaussianMPC).

    Args:
        config: the settings; counts and options are fixed here, so the hot loop has no branches.
        rollout: a :class:`Rollout` (optionally with ``action_bounds``).
        device, dtype: where every tensor of the optimizer lives (CPU or CUDA); the rollout
            receives actions on them.

    Attributes: ``nu``, ``N`` (``num_particles``), ``H`` (``horizon``); ``mean`` ``(H, nu)``
    the policy mean; ``std`` ``(nu,)``; ``kept`` ``(n_keep, H, nu)`` the sequences carried to the
    next iteration; ``best_actions`` ``(H, nu)`` the lowest-cost particle of the last iteration;
    ``lower``/``upper`` ``(nu,)`` the bounds (±inf without). The rollout's ``action_bounds`` are
    read once, here; rebuild the optimizer to change them.
    """

    def __init__(
        self,
        config: MPPIConfig,
        rollout: Rollout,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ):
        if not isinstance(rollout, Rollout):
            raise ConfigError(f"{type(rollout).__name__} is not a Rollout: it needs an int action_dim and "
                              f"cost(state, actions (N, H, nu)) -> (N, H)")
        self.config = config
        self.rollout = rollout
        self.device = torch.device(device)
        self.dtype = dtype
        nu = int(rollout.action_dim)
        if nu < 1:
            raise ConfigError(f"rollout.action_dim must be >= 1, got {nu}")
        self.nu = nu
        self.N = config.num_particles
        self.H = config.horizon
        self.n_sampled = config.num_sampled
        self.n_null = config.num_null
        self.n_keep = config.num_best_keep
        self.n_guide = config.guide_particles
        self.n_mean = int(config.keep_mean)

        self._init_std = _as_float_tensor(config.init_std, nu, "init_std", self.device, dtype)
        self._min_var = torch.tensor(config.min_std**2, device=self.device, dtype=dtype)
        self._gamma_seq = config.gamma ** torch.arange(self.H, device=self.device, dtype=dtype)
        self._s_mean = float(config.step_size_mean)
        self._s_cov = float(config.step_size_cov)
        self._neg_inv_beta = -1.0 / float(config.beta)

        bounds = getattr(rollout, "action_bounds", None)
        self._clamp: Callable[[torch.Tensor], Any]
        if bounds is None:
            self.lower = torch.full((nu,), -math.inf, device=self.device, dtype=dtype)
            self.upper = torch.full((nu,), math.inf, device=self.device, dtype=dtype)
            self._clamp = _no_clamp
        else:
            lo, hi = bounds
            self.lower = _as_float_tensor(lo, nu, "action_bounds[0]", self.device, dtype)
            self.upper = _as_float_tensor(hi, nu, "action_bounds[1]", self.device, dtype)
            if not bool(torch.all(self.lower <= self.upper)):
                raise ConfigError("action_bounds: lower must be <= upper in every dimension")
            lo_t, hi_t = self.lower, self.upper
            self._clamp = lambda a: a.clamp_(min=lo_t, max=hi_t)

        self.noise: NoiseSampler
        if config.noise == "halton_bspline":
            self.noise = HaltonBSplineNoise(
                self.n_sampled, self.H, nu, num_knots=config.num_knots, degree=config.spline_degree,
                antithetic=config.antithetic, seed=config.seed, device=self.device, dtype=dtype,
            )
        else:
            self.noise = FilteredGaussianNoise(
                self.n_sampled, self.H, nu, filter_coeff=config.filter_coeff,
                antithetic=config.antithetic, seed=config.seed, device=self.device, dtype=dtype,
            )

        # the sampling coordinates, decided here: plain (a = mean + std ⊙ ε) or the rollout's basis
        self._basis_of: Callable[[Any], torch.Tensor | None] = _no_basis
        self._sample: Callable[[torch.Tensor], Any] = self._sample_plain
        self._coords: Callable[[torch.Tensor], torch.Tensor] = _identity
        if config.shaped_noise:
            if not isinstance(rollout, ShapedRollout):
                raise ConfigError(f"shaped_noise needs a rollout with noise_basis(state); "
                                  f"{type(rollout).__name__} has none")
            self._basis_of = rollout.noise_basis
            self._sample = self._sample_shaped
            self._coords = self._shaped_coords
        self._guides_of: Callable[[Any], torch.Tensor | None] = _no_basis  # (returns None: no guides)
        if self.n_guide > 0:
            if not isinstance(rollout, GuidedRollout):
                raise ConfigError(f"guide_particles needs a rollout with guide_actions(state, n); "
                                  f"{type(rollout).__name__} has none")
            n_guide, guided = self.n_guide, rollout
            self._guides_of = lambda state: guided.guide_actions(state, n_guide)
        eye = torch.eye(nu, device=self.device, dtype=dtype)
        self._basis = eye  #: (nu, nu) M of the current optimize() (shaped_noise)
        self._basis_inv = eye

        self._fill_zero = config.shift_fill == "zero"
        self._update_cov: Callable[[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor], None] = (
            self._cov_step if self._s_cov > 0.0 else _no_cov_step
        )

        # particle buffer: [sampled | null | guides | kept | mean]
        self._actions = torch.zeros(self.N, self.H, nu, device=self.device, dtype=dtype)
        i0 = self.n_sampled
        i1 = i0 + self.n_null
        i2 = i1 + self.n_guide
        self._sl_sampled = slice(0, i0)
        self._sl_null = slice(i0, i1)
        self._sl_guide = slice(i1, i2)
        self._sl_keep = slice(i2, i2 + self.n_keep)
        self._sl_mean = slice(i2 + self.n_keep, self.N)
        self._null = torch.zeros(self.n_null, self.H, nu, device=self.device, dtype=dtype)
        self._clamp(self._null)

        self.mean = torch.zeros(self.H, nu, device=self.device, dtype=dtype)
        self.var = self._init_std.square()
        self.kept = torch.zeros(self.n_keep, self.H, nu, device=self.device, dtype=dtype)
        self.best_actions = torch.zeros(self.H, nu, device=self.device, dtype=dtype)
        self.reset()

    # --- state ------------------------------------------------------------------------------
    @torch.inference_mode()
    def reset(self, seed: int | None = None) -> None:
        """Back to the initial policy: zero mean (clamped to bounds), ``init_std``, kept = mean.

        The noise is re-seeded from ``seed`` (None: ``config.seed``), so a reset optimizer
        repeats exactly what a fresh one with that seed would do.
        """
        self.mean.zero_()
        self._clamp(self.mean)
        self.var = self._init_std.square().clone()
        self.kept.copy_(self.mean.expand_as(self.kept))
        self.best_actions.copy_(self.mean)
        self.noise.reseed(self.config.seed if seed is None else int(seed))
        self._actions[self._sl_null] = self._null

    @property
    def std(self) -> torch.Tensor:
        """``(nu,)`` current policy standard deviation (action units)."""
        return self.var.sqrt()

    @torch.inference_mode()
    def set_mean(self, actions: torch.Tensor) -> None:
        """Set the mean sequence to ``actions`` ``(H, nu)`` (clamped), e.g. from a known plan.

        The kept best sequences are replaced by the new mean too (the old ones are stale).
        """
        a = torch.as_tensor(actions, device=self.device, dtype=self.dtype)
        if a.shape != (self.H, self.nu):
            raise InputError(f"mean actions must have shape ({self.H}, {self.nu}), got {tuple(a.shape)}")
        if not bool(torch.isfinite(a).all()):
            raise InputError("mean actions must be finite")
        self.mean.copy_(a)
        self._clamp(self.mean)
        self.kept = self.mean.expand(self.n_keep, self.H, self.nu).clone()

    def action(self) -> torch.Tensor:
        """``(nu,)`` the first action of the mean sequence (a copy)."""
        return self.mean[0].clone()

    @torch.inference_mode()
    def shift(self, steps: int = 1) -> None:
        """Warm start: move the mean (and kept sequences) ``steps`` control steps forward.

        The freed last steps repeat the last action (``shift_fill: repeat``) or are zero
        (``zero``, clamped to the bounds). ``steps >= H`` leaves only the fill.
        """
        if steps <= 0:
            return
        k = min(int(steps), self.H)
        for seq in (self.mean, self.kept, self.best_actions):
            _shift_seq(seq, k, self._fill_zero)
            if self._fill_zero:
                self._clamp(seq)

    # --- the optimizer ----------------------------------------------------------------------
    def _cov_step(
        self, actions: torch.Tensor, w: torch.Tensor, mean_old: torch.Tensor, ok: torch.Tensor
    ) -> None:
        d2 = self._coords(actions - mean_old).square()  # (N, H, nu) in the sampling coordinates
        var_new = torch.einsum("n,nhu->u", w, d2) / self.H
        s = self._s_cov * ok.to(self.dtype)  # 0 when no particle was valid
        self.var = torch.maximum((1.0 - s) * self.var + s * var_new, self._min_var)

    def _sample_plain(self, out: torch.Tensor) -> None:
        torch.addcmul(self.mean, self.noise.sample(), self.var.sqrt(), out=out)

    def _sample_shaped(self, out: torch.Tensor) -> None:
        torch.add(self.mean, (self.noise.sample() * self.var.sqrt()) @ self._basis.T, out=out)

    def _shaped_coords(self, dev: torch.Tensor) -> torch.Tensor:
        return dev @ self._basis_inv.T  # z = M⁻¹ (a - mean)

    def _iterate(self, state: Any) -> torch.Tensor:
        """One MPPI iteration; returns the stats tensor [best J, mean J, ESS, entropy, finite count]."""
        acts = self._actions
        sampled = acts[self._sl_sampled]
        self._sample(sampled)
        self._clamp(sampled)
        acts[self._sl_keep] = self.kept
        acts[self._sl_mean] = self.mean

        costs = self.rollout.cost(state, acts)
        if costs.shape != (self.N, self.H):
            raise InputError(
                f"rollout.cost returned shape {tuple(costs.shape)}, expected (N, H) = ({self.N}, {self.H})"
            )
        total = costs.to(self.dtype) @ self._gamma_seq
        total = torch.nan_to_num(total, nan=math.inf, posinf=math.inf, neginf=math.inf)
        finite = torch.isfinite(total)
        best_j, best_i = total.min(dim=0)
        ok = torch.isfinite(best_j)
        logits = (total - best_j) * self._neg_inv_beta  # 0 for the best, -inf for invalid
        logits = torch.where(finite, logits, torch.full_like(logits, -math.inf))
        w = torch.softmax(logits, dim=0)
        w = torch.where(ok, w, torch.zeros_like(w))  # all invalid: no update

        mean_old = self.mean
        weighted = torch.einsum("n,nhu->hu", w, acts)
        s = self._s_mean * ok.to(self.dtype)
        self.mean = (1.0 - s) * mean_old + s * weighted
        self._clamp(self.mean)  # a convex combination, but rounding can step over a bound
        self._update_cov(acts, w, mean_old, ok)

        if self.n_keep > 0:
            idx = torch.topk(total, self.n_keep, largest=False).indices
            self.kept = acts.index_select(0, idx)
        self.best_actions = acts.index_select(0, best_i.reshape(1))[0]  # no host sync

        ess = 1.0 / w.square().sum()
        entropy = -(w * torch.log(w.clamp_min(1e-30))).sum()
        n_fin = finite.sum().to(self.dtype)
        mean_j = torch.where(finite, total, torch.zeros_like(total)).sum() / n_fin.clamp_min(1.0)
        return torch.stack([best_j.to(self.dtype), mean_j, ess, entropy, n_fin])

    @torch.inference_mode()
    def optimize(self, state: Any, deadline: float = math.inf) -> tuple[torch.Tensor, dict[str, float]]:
        """Run ``config.iterations`` MPPI iterations at ``state``; with a ``deadline`` [s] on
        ``time.perf_counter``, each iteration after the first only if it is predicted (at the
        duration of the one before) to end by then: an anytime budget for real time (inf: every
        iteration). On an asynchronous device (CUDA) an iteration's duration is its launch time,
        so the budget binds later there.

        Returns:
            mean_actions: ``(H, nu)`` the updated mean sequence (a copy; action units).
            info: ``best_cost`` (lowest discounted total J of the last iteration), ``mean_cost``
                (mean J of its finite particles), ``ess`` (effective sample size 1/Σw², in
                particles), ``entropy`` (of the weights, nats; ≤ log N), ``num_finite``
                (particles with a finite cost), ``elapsed_ms`` (wall time of the call including
                one device sync), ``iterations`` (those run).

        Raises:
            InputError: the rollout returned a wrongly shaped cost, or no particle had a finite
                cost (the policy is then left unchanged).
        """
        t0 = time.perf_counter()
        basis = self._basis_of(state)
        if basis is not None:
            if basis.shape != (self.nu, self.nu):
                raise InputError(f"rollout.noise_basis returned shape {tuple(basis.shape)}, expected "
                                 f"({self.nu}, {self.nu})")
            self._basis = basis.to(device=self.device, dtype=self.dtype)
            self._basis_inv = torch.linalg.inv(self._basis)
        guides = self._guides_of(state)
        if guides is not None:
            if guides.shape != (self.n_guide, self.H, self.nu):
                raise InputError(f"rollout.guide_actions returned shape {tuple(guides.shape)}, expected "
                                 f"({self.n_guide}, {self.H}, {self.nu})")
            g = self._actions[self._sl_guide]
            g.copy_(guides)
            self._clamp(g)
        t_it = time.perf_counter()
        stats = self._iterate(state)
        done = 1
        for _ in range(self.config.iterations - 1):
            now = time.perf_counter()
            if now + (now - t_it) > deadline:
                break
            t_it = now
            stats = self._iterate(state)
            done += 1
        best, mean_j, ess, ent, n_fin = stats.tolist()  # the one host sync per call
        elapsed = (time.perf_counter() - t0) * 1e3
        if not math.isfinite(best):
            raise InputError("rollout.cost gave no particle a finite cost; the policy was not updated")
        info = {
            "best_cost": best,
            "mean_cost": mean_j,
            "ess": ess,
            "entropy": ent,
            "num_finite": n_fin,
            "elapsed_ms": elapsed,
            "iterations": float(done),
        }
        return self.mean.clone(), info


def _no_basis(state: Any) -> None:
    return None


def _identity(x: torch.Tensor) -> torch.Tensor:
    return x


def _no_clamp(a: torch.Tensor) -> torch.Tensor:
    return a


def _no_cov_step(actions: torch.Tensor, w: torch.Tensor, mean_old: torch.Tensor, ok: torch.Tensor) -> None:
    return None


def _shift_seq(seq: torch.Tensor, k: int, fill_zero: bool) -> None:
    """In place: ``seq[..., :H-k, :] = seq[..., k:, :]`` and fill the last ``k`` steps."""
    H = seq.shape[-2]
    if k < H:
        seq[..., : H - k, :] = seq[..., k:, :].clone()
    if fill_zero:
        seq[..., H - k :, :] = 0.0
    else:
        seq[..., H - k :, :] = seq[..., H - k - 1 : H - k, :] if k < H else seq[..., H - 1 :, :]
