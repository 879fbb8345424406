"""An ensemble of K value (or one-step cost) MLPs as ONE batched network with stacked weights.

Member ``i`` of a ``ValueEnsemble`` with hidden sizes ``(h_1, ..., h_L)`` maps an observation
``o`` (D features, :mod:`cvmpc_ros.learning.observations`) to

    u_0 = (o - in_shift) / in_scale                       (input normalisation, shared)
    u_l = act(LN_i,l(u_{l-1} W_i,l + b_i,l))                l = 1..L  (LN optional)
    V_i(o) = out_scale * (u_L W_i,out + b_i,out) + out_shift

with the weights of all members stacked: ``w{li}`` is ``(K, in, out)``, ``b{li}`` is
``(K, 1, out)``, so one ``torch.baddbmm`` evaluates every member. Each member is initialised
from its own seed (``numpy.random.SeedSequence(seed).spawn(K)``), so member ``i`` of a
K = 80 ensemble starts exactly like member ``i`` of a K = 10 one with the same seed.

The normaliser (``in_shift``, ``in_scale``, ``out_shift``, ``out_scale``) is a set of buffers:
it travels with the weights (:mod:`cvmpc_ros.learning.model_io`). Training works in the
normalised output units (``V / out_scale``); :meth:`ValueEnsemble.forward` and
:meth:`ValueEnsemble.evaluate` return values in cost units.

:meth:`ValueEnsemble.evaluate` is the fast inference path for the MPC: no autograd, the
normalisers folded into the first and last layers, and the states processed in chunks of
``chunk`` (512 by default) so the ``K x chunk x h`` intermediates stay in cache — measured here
(DESIGN.md) about 5x faster than one pass over 5,120 states.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from cvmpc_ros.errors import ConfigError, InputError
from cvmpc_ros.learning.observations import check_obs_set, observe
from cvmpc_ros.learning.observations import obs_dim as _obs_dim

ACTIVATIONS = ("relu", "silu", "tanh")
NORMALISERS = ("standard", "minmax")


def _act(name: str, x: torch.Tensor, inplace: bool = False) -> torch.Tensor:
    if name == "relu":
        return x.relu_() if inplace else torch.relu(x)
    if name == "silu":
        return F.silu(x, inplace=inplace)
    return x.tanh_() if inplace else torch.tanh(x)


class ValueEnsemble(nn.Module):
    """K independently initialised MLPs ``R^D -> R`` evaluated together.

    Args:
        obs_dim: number of input features D.
        K: ensemble size.
        hidden: hidden layer sizes.
        activation: ``relu``, ``silu`` or ``tanh``.
        layer_norm: LayerNorm (per member affine) after each hidden affine map, before the
            activation (the paper's code used it).
        seed: initialisation seed (member i uses the i-th child of ``SeedSequence(seed)``).
        obs_set: the observation set the inputs are (lets :meth:`evaluate_states` take 24-vectors).
    """

    in_shift: torch.Tensor  #: (D,) input shift (feature units)
    in_scale: torch.Tensor  #: (D,) input scale (feature units)
    out_shift: torch.Tensor  #: () output shift (cost units)
    out_scale: torch.Tensor  #: () output scale (cost units)

    def __init__(
        self,
        obs_dim: int,
        K: int,
        hidden: Sequence[int] = (32, 32),
        activation: str = "relu",
        layer_norm: bool = False,
        seed: int = 0,
        obs_set: str | None = None,
    ):
        super().__init__()
        if obs_dim < 1 or K < 1 or not hidden or any(int(h) < 1 for h in hidden):
            raise ConfigError(f"bad ensemble shape: obs_dim={obs_dim}, K={K}, hidden={list(hidden)}")
        if activation not in ACTIVATIONS:
            raise ConfigError(f"unknown activation '{activation}'; known: {', '.join(ACTIVATIONS)}")
        if obs_set is not None and obs_dim != _obs_dim(check_obs_set(obs_set)):
            raise ConfigError(f"obs_set '{obs_set}' has {_obs_dim(obs_set)} features, not {obs_dim}")
        self.D = int(obs_dim)
        self.K = int(K)
        self.hidden = tuple(int(h) for h in hidden)
        self.activation = activation
        self.layer_norm = bool(layer_norm)
        self.seed = int(seed)
        self.obs_set = obs_set
        sizes = (self.D, *self.hidden, 1)
        self.n_layers = len(sizes) - 1  #: affine maps, the last one is the output
        for li in range(self.n_layers):
            self.register_parameter(f"w{li}", nn.Parameter(torch.empty(self.K, sizes[li], sizes[li + 1])))
            self.register_parameter(f"b{li}", nn.Parameter(torch.empty(self.K, 1, sizes[li + 1])))
        if self.layer_norm:
            for li, h in enumerate(self.hidden):
                self.register_parameter(f"ln{li}_g", nn.Parameter(torch.ones(self.K, 1, h)))
                self.register_parameter(f"ln{li}_b", nn.Parameter(torch.zeros(self.K, 1, h)))
        self.register_buffer("in_shift", torch.zeros(self.D))
        self.register_buffer("in_scale", torch.ones(self.D))
        self.register_buffer("out_shift", torch.zeros(()))
        self.register_buffer("out_scale", torch.ones(()))
        self.reset_parameters()

    @property
    def device(self) -> torch.device:
        return self.in_shift.device

    # -- construction -------------------------------------------------------------------------
    def reset_parameters(self) -> None:
        """Initialise every member from its own seed.

        Hidden layers: He-uniform weights (``U(-sqrt(6/fan_in), sqrt(6/fan_in))``; for tanh the
        Glorot-like ``sqrt(3/fan_in)``), biases ``U(-1/sqrt(fan_in), 1/sqrt(fan_in))`` — non-zero
        biases move each member's kinks to different places, which is where ensemble diversity
        away from the data comes from. Output layer: ``U(-1/sqrt(fan_in), 1/sqrt(fan_in))``.
        """
        seeds = np.random.SeedSequence(self.seed).spawn(self.K)
        gain = 3.0 if self.activation == "tanh" else 6.0
        with torch.no_grad():
            for k, ss in enumerate(seeds):
                g = torch.Generator().manual_seed(int(ss.generate_state(1, dtype=np.uint64)[0] >> 1))
                for li in range(self.n_layers):
                    w: torch.Tensor = getattr(self, f"w{li}")
                    b: torch.Tensor = getattr(self, f"b{li}")
                    fan_in = w.shape[1]
                    wb = math.sqrt(gain / fan_in) if li < self.n_layers - 1 else 1.0 / math.sqrt(fan_in)
                    w[k].copy_((torch.rand(w.shape[1:], generator=g, dtype=torch.float64) * 2 - 1) * wb)
                    b[k].copy_((torch.rand(b.shape[1:], generator=g, dtype=torch.float64) * 2 - 1) / math.sqrt(fan_in))

    def fit_normaliser(
        self,
        obs: np.ndarray | torch.Tensor,
        kind: str = "standard",
        min_scale: float = 1e-2,
        out_scale: float = 1.0,
        out_shift: float = 0.0,
    ) -> None:
        """Set the input normaliser from data ``obs (N, D)`` and the output scale.

        ``standard``: shift = mean, scale = std; ``minmax``: map [min, max] to [-1, 1]. Scales are
        floored at ``min_scale`` (feature units) so a feature that is constant in the data — a
        rotation entry of a tray that never tilted — does not blow up when the MPC varies it.
        """
        if kind not in NORMALISERS:
            raise ConfigError(f"unknown normaliser '{kind}'; known: {', '.join(NORMALISERS)}")
        o = torch.as_tensor(np.asarray(obs) if not isinstance(obs, torch.Tensor) else obs, dtype=torch.float64)
        if o.ndim != 2 or o.shape[1] != self.D or o.shape[0] == 0:
            raise InputError(f"normaliser data must be (N>0, {self.D}), got {tuple(o.shape)}")
        if kind == "standard":
            shift = o.mean(0)
            scale = o.std(0, correction=0)
        else:
            lo, hi = o.min(0).values, o.max(0).values
            shift = (lo + hi) / 2
            scale = (hi - lo) / 2
        scale = scale.clamp_min(float(min_scale))
        if not (math.isfinite(out_scale) and out_scale > 0 and math.isfinite(out_shift)):
            raise InputError(f"output scale must be finite and > 0, got {out_scale} (shift {out_shift})")
        with torch.no_grad():
            self.in_shift.copy_(shift)
            self.in_scale.copy_(scale)
            self.out_scale.fill_(float(out_scale))
            self.out_shift.fill_(float(out_shift))

    # -- training path (autograd) ---------------------------------------------------------------
    def normalise_input(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.in_shift) / self.in_scale

    def net(self, u: torch.Tensor, members: torch.Tensor | None = None) -> torch.Tensor:
        """Normalised outputs ``(M, B)`` for normalised inputs ``u``: ``(B, D)`` shared by all
        members, or ``(M, B, D)`` one batch per member; ``members`` (M,) selects a subset."""
        params = [getattr(self, f"w{li}") for li in range(self.n_layers)]
        biases = [getattr(self, f"b{li}") for li in range(self.n_layers)]
        lns = [(getattr(self, f"ln{li}_g"), getattr(self, f"ln{li}_b")) for li in range(len(self.hidden))] \
            if self.layer_norm else []
        if members is not None:
            params = [p.index_select(0, members) for p in params]
            biases = [b.index_select(0, members) for b in biases]
            lns = [(g.index_select(0, members), b.index_select(0, members)) for g, b in lns]
        M = params[0].shape[0]
        if u.ndim == 2:
            h = torch.matmul(u, params[0]) + biases[0]  # (B, D) @ (M, D, h) -> (M, B, h)
        elif u.ndim == 3 and u.shape[0] == M:
            h = torch.baddbmm(biases[0], u, params[0])
        else:
            raise InputError(f"ensemble input must be (B, {self.D}) or ({M}, B, {self.D}), got {tuple(u.shape)}")
        for li in range(len(self.hidden)):
            if li > 0:
                h = torch.baddbmm(biases[li], h, params[li])
            if self.layer_norm:
                g, b = lns[li]
                h = F.layer_norm(h, (h.shape[-1],)) * g + b
            h = _act(self.activation, h)
        return torch.baddbmm(biases[-1], h, params[-1]).squeeze(-1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Values ``(K, B)`` (cost units) of observations ``(B, D)`` or ``(K, B, D)``; differentiable."""
        return self.net(self.normalise_input(obs)) * self.out_scale + self.out_shift

    def forward_members(self, obs: torch.Tensor, members: torch.Tensor) -> torch.Tensor:
        """Values ``(M, B)`` of the members ``members`` (M,) for obs ``(B, D)`` or ``(M, B, D)``."""
        members = torch.as_tensor(members, dtype=torch.long, device=self.device)
        if members.ndim != 1 or members.numel() == 0 or int(members.min()) < 0 or int(members.max()) >= self.K:
            raise InputError(f"members must be a non-empty 1-D index into 0..{self.K - 1}")
        return self.net(self.normalise_input(obs), members) * self.out_scale + self.out_shift

    # -- fast inference path --------------------------------------------------------------------
    def _folded(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Weights with the input normaliser folded into layer 0 and the output scale into the last."""
        ws = [getattr(self, f"w{li}").detach() for li in range(self.n_layers)]
        bs = [getattr(self, f"b{li}").detach() for li in range(self.n_layers)]
        inv = 1.0 / self.in_scale
        w0 = ws[0] * inv[None, :, None]
        b0 = bs[0] - torch.matmul((self.in_shift * inv)[None, None, :], ws[0])
        wl = ws[-1] * self.out_scale
        bl = bs[-1] * self.out_scale + self.out_shift
        return [w0, *ws[1:-1], wl], [b0, *bs[1:-1], bl]

    @torch.no_grad()
    def evaluate(self, obs: torch.Tensor, chunk: int = 512) -> torch.Tensor:
        """Values ``(K, ...)`` (cost units) of observations ``(..., D)``, without autograd, in
        chunks of ``chunk`` states (0 = one pass)."""
        if obs.shape[-1] != self.D:
            raise InputError(f"observations must have {self.D} features, got shape {tuple(obs.shape)}")
        lead = obs.shape[:-1]
        x = obs.reshape(-1, self.D).to(self.in_shift.dtype)
        B = x.shape[0]
        ws, bs = self._folded()
        lns = [(getattr(self, f"ln{li}_g"), getattr(self, f"ln{li}_b")) for li in range(len(self.hidden))] \
            if self.layer_norm else []
        out = torch.empty(self.K, B, dtype=x.dtype, device=x.device)
        step = B if chunk <= 0 else int(chunk)
        for s in range(0, B, max(step, 1)):
            xc = x[s : s + step]
            h = torch.baddbmm(bs[0], xc.unsqueeze(0).expand(self.K, -1, -1), ws[0])
            for li in range(len(self.hidden)):
                if li > 0:
                    h = torch.baddbmm(bs[li], h, ws[li])
                if self.layer_norm:
                    g, b = lns[li]
                    h = torch.addcmul(b, F.layer_norm(h, (h.shape[-1],)), g)
                h = _act(self.activation, h, inplace=True)
            out[:, s : s + step] = torch.baddbmm(bs[-1], h, ws[-1]).squeeze(-1)
        return out.reshape(self.K, *lead)

    @torch.no_grad()
    def evaluate_states(self, x: torch.Tensor, chunk: int = 512) -> torch.Tensor:
        """Values ``(K, ...)`` of tray states ``(..., 24)`` through this ensemble's ``obs_set``."""
        if self.obs_set is None:
            raise InputError("this ensemble has no obs_set: call evaluate() on observations instead")
        return self.evaluate(observe(x, self.obs_set), chunk=chunk)

    def flops_per_state(self) -> int:
        """Multiply-adds x 2 of one state through all K members (biases, activations not counted)."""
        sizes = (self.D, *self.hidden, 1)
        return 2 * self.K * sum(sizes[i] * sizes[i + 1] for i in range(len(sizes) - 1))

    def extra_repr(self) -> str:
        return (f"K={self.K}, D={self.D}, hidden={list(self.hidden)}, activation={self.activation}, "
                f"layer_norm={self.layer_norm}, obs_set={self.obs_set}")


def ensemble_timing(model: ValueEnsemble, B: int, chunk: int = 512, repeats: int = 20,
                    warmup: int = 3) -> dict[str, float]:
    """Median wall time of ``model.evaluate`` on ``B`` random states and the GFLOP/s it achieves."""
    dev = model.device
    x = torch.randn(B, model.D, device=dev, generator=None) * model.in_scale + model.in_shift
    ts = []
    for i in range(warmup + repeats):
        if dev.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        model.evaluate(x, chunk=chunk)
        if dev.type == "cuda":
            torch.cuda.synchronize()
        if i >= warmup:
            ts.append(time.perf_counter() - t0)
    med = float(np.median(ts))
    return {"B": float(B), "chunk": float(chunk), "ms": med * 1e3,
            "gflops": model.flops_per_state() * B / med / 1e9}


def ensemble_gflops(model: ValueEnsemble, B: int, chunk: int = 512, repeats: int = 20) -> float:
    """Achieved GFLOP/s of ``model.evaluate`` on ``B`` states (median of ``repeats`` runs)."""
    return ensemble_timing(model, B, chunk=chunk, repeats=repeats)["gflops"]
