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

:meth:`ValueEnsemble.evaluate_columns` (and :meth:`ValueEnsemble.evaluate` over it) is the fast
inference path for the MPC: no autograd; weights packed once (:meth:`ValueEnsemble.packed`) with
the normaliser and every bias folded in, so each layer is a single GEMM with no bias or copy
pass; one state per column (the layout the batched kinematics produces, so the observation is
a few strided copies, :func:`~cvmpc_ros.learning.observations.observe_columns`); tiles of members
x states sized to stay in L2; and optionally the members split over single-threaded workers.
Measured here (K = 80, (32, 32), the 4,000 states of one stride-1 CV-MPC pass, one thread):
~10.6 ms, ~90 GFLOP/s, about 60 % of this CPU's one-thread 2048² float32 matmul; the previous
batched ``baddbmm`` pass over (K, chunk, h) intermediates took 21-35 ms (about 28 %), a third of
it in the ``copy_`` of broadcast biases and expanded inputs.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from cvmpc_ros.errors import ConfigError, InputError
from cvmpc_ros.learning.observations import check_obs_set, observe
from cvmpc_ros.learning.observations import obs_dim as _obs_dim

ACTIVATIONS = ("relu", "silu", "tanh")
NORMALISERS = ("standard", "minmax")

#: Hidden activations per tile of :meth:`ValueEnsemble.evaluate_columns` (float32: 512 KB, two
#: buffers in a 2 MB L2). Measured on this project's 2-core Xeon (AVX-512, 2 MB L2 per core), one
#: thread, K 80 x (32, 32), 4000 states: ~70-90 GFLOP/s for tiles of 1-4 members x 1000-4000
#: states (g c ~ 4000), 45-65 for tiles a quarter or four times that size, 23-35 for 250-state tiles.
TILE_FLOATS = 1 << 17
_LN_EPS = 1e-5  #: F.layer_norm's default, as in net()


class _Packed(NamedTuple):
    key: tuple[object, ...]  #: what the weights were built from (pointers, versions, dtypes, devices)
    mats: list[torch.Tensor]  #: per layer, bias and the constant unit folded in (ValueEnsemble.packed)
    member: list[list[torch.Tensor]]  #: per layer, the K members' (out, in) views of ``mats``
    ln: list[tuple[torch.Tensor, torch.Tensor]]  #: per hidden layer, (K, h, 1) LayerNorm gain, shift


_POOLS: dict[tuple[int, int], ThreadPoolExecutor] = {}
_POOLS_LOCK = threading.Lock()
_POOL_PREFIX = "cvmpc-ensemble"


def _pool(n: int) -> ThreadPoolExecutor:
    """A process-wide pool of ``n`` threads that each run torch single-threaded (one per process:
    a child forked from a process that had one gets its own, as the threads do not survive a fork)."""
    key = (os.getpid(), n)
    with _POOLS_LOCK:
        pool = _POOLS.get(key)
        if pool is None:
            pool = ThreadPoolExecutor(n, thread_name_prefix=_POOL_PREFIX)
            # Start all n threads now (each task waits until every thread holds one) and make each
            # single-threaded. torch initialises a thread's count lazily, at its first parallel
            # op or get_num_threads, from the process default: so initialise first, then set 1.
            # set_num_threads also sets that default, so the caller's count is put back afterwards.
            mine = torch.get_num_threads()
            ready = threading.Barrier(n)

            def init() -> None:
                torch.get_num_threads()
                torch.set_num_threads(1)
                ready.wait()

            for f in [pool.submit(init) for _ in range(n)]:
                f.result()
            torch.set_num_threads(mine)
            _POOLS[key] = pool
        return pool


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
        self._packed: _Packed | None = None  # the inference weights (packed())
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
    def packed(self) -> _Packed:
        """The inference weights, built once and rebuilt only when a parameter, a buffer, the device
        or the dtype changed (training steps, ``load_state_dict``, ``fit_normaliser``, ``.to``).

        Layout ("columns": one state per column, features down the rows): every layer maps
        ``(in + 1, c)`` to ``(out + 1, c)`` for each member, the extra row being a constant 1 that
        carries the next layer's bias, so every layer is one plain GEMM with no bias pass:
        layer 0 is ``(K (h_1 + 1), D + 1) @ (D + 1, c)`` (all members share the input), hidden layer
        l is ``(K, h_l + 1, h_{l-1} + 1) @ (K, h_{l-1} + 1, c)``, the output ``(K, 1, h_L + 1)``. The
        normaliser is folded in (in float64, then cast to the model's dtype).
        """
        tensors = [*self.parameters(), *self.buffers()]
        key = tuple((t.data_ptr(), t._version, t.dtype, str(t.device)) for t in tensors)
        pk = self._packed
        if pk is not None and pk.key == key:
            return pk
        with torch.no_grad():
            dt, dev = self.in_shift.dtype, self.device

            def f64(name: str) -> torch.Tensor:  # on the CPU: not every device has float64
                return getattr(self, name).detach().to("cpu", torch.float64)

            ws = [f64(f"w{li}") for li in range(self.n_layers)]
            bs = [f64(f"b{li}") for li in range(self.n_layers)]
            inv = 1.0 / f64("in_scale")
            bs[0] = bs[0] - torch.matmul((f64("in_shift") * inv)[None, None, :], ws[0])
            ws[0] = ws[0] * inv[None, :, None]
            ws[-1] = ws[-1] * f64("out_scale")
            bs[-1] = bs[-1] * f64("out_scale") + f64("out_shift")
            mats = []
            for li in range(self.n_layers):
                w, b = ws[li], bs[li]  # (K, in, out), (K, 1, out)
                last = li == self.n_layers - 1
                n_out = w.shape[2] + (0 if last else 1)
                a = torch.zeros(self.K, n_out, w.shape[1] + 1, dtype=torch.float64)
                a[:, : w.shape[2], :-1] = w.transpose(1, 2)
                a[:, : w.shape[2], -1] = b[:, 0]
                if not last:
                    a[:, -1, -1] = 1.0  # the constant unit: 1 in, 1 out
                mats.append(a.to(dev, dt).contiguous())
            mats[0] = mats[0].reshape(-1, self.D + 1)  # all members in one GEMM
            ln = []
            if self.layer_norm:
                for li in range(len(self.hidden)):
                    g = getattr(self, f"ln{li}_g").detach().transpose(1, 2).to(dt).contiguous()  # (K, h, 1)
                    b = getattr(self, f"ln{li}_b").detach().transpose(1, 2).to(dt).contiguous()
                    ln.append((g, b))
        member = [list(mats[0].split(self.hidden[0] + 1)), *[list(mt.unbind(0)) for mt in mats[1:]]]
        self._packed = _Packed(key, mats, member, ln)
        return self._packed

    def input_columns(self, B: int) -> torch.Tensor:
        """A ``(D + 1, B)`` input buffer for :meth:`evaluate_columns`: write observation ``b`` into
        column ``b`` of rows ``0..D-1``; the last row is ones (it carries layer 0's bias)."""
        x = torch.empty(self.D + 1, B, dtype=self.in_shift.dtype, device=self.device)
        x[self.D] = 1.0
        return x

    @torch.no_grad()
    def evaluate(self, obs: torch.Tensor, chunk: int = 0, members: int = 0, workers: int = 1) -> torch.Tensor:
        """Values ``(M, ...)`` (cost units) of observations ``(..., D)`` without autograd: the first
        ``members`` members (0: all K), see :meth:`evaluate_columns` for ``chunk`` and ``workers``."""
        if obs.shape[-1] != self.D:
            raise InputError(f"observations must have {self.D} features, got shape {tuple(obs.shape)}")
        lead = obs.shape[:-1]
        x = obs.reshape(-1, self.D)
        xa = self.input_columns(x.shape[0])
        xa[: self.D].copy_(x.T)
        v = self.evaluate_columns(xa, chunk=chunk, members=members, workers=workers)
        return v.reshape(v.shape[0], *lead)

    @torch.no_grad()
    def evaluate_columns(self, xa: torch.Tensor, chunk: int = 0, members: int = 0, workers: int = 1) -> torch.Tensor:
        """Values ``(M, B)`` of the observations in the columns of ``xa`` ``(D + 1, B)`` (last row
        ones: :meth:`input_columns`), for the first ``members`` members (0: all K).

        The work is cut into tiles of ``g`` members x ``c`` states whose hidden activations
        (``g (h + 1) c`` numbers) stay in a core's L2 cache (:data:`TILE_FLOATS`): ``c`` is
        ``chunk`` states (0: all states, split evenly into pieces of at most ``2 TILE_FLOATS /
        (h + 1)``) and ``g`` follows from it. ``workers`` > 1 splits the members over that many
        threads that each run torch single-threaded (on CPU: no OpenMP barrier per small kernel,
        which both cores would otherwise wait at hundreds of times per pass). On CUDA it is one
        tile of all members and all states (``chunk`` states if given) and ``workers`` is ignored.
        """
        if xa.ndim != 2 or xa.shape[0] != self.D + 1:
            raise InputError(f"input columns must be ({self.D + 1}, B), got shape {tuple(xa.shape)}")
        M = self.K if members <= 0 else min(int(members), self.K)
        pk = self.packed()
        xa = xa.to(pk.mats[0].dtype)
        B = xa.shape[1]
        out = torch.empty(M, 1, B, dtype=xa.dtype, device=xa.device)
        if B == 0:
            return out.view(M, B)
        g, c = self._tiles(M, B, chunk, xa.device)
        n_work = 1 if xa.device.type != "cpu" else max(1, min(int(workers), M, -(-M * B // (g * c))))
        if n_work == 1 or threading.current_thread().name.startswith(_POOL_PREFIX):  # (no nested pools)
            self._run(pk, xa, out, 0, M, g, c)
            return out.view(M, B)
        bounds = [M * i // n_work for i in range(n_work + 1)]
        futs = [_pool(n_work).submit(self._run, pk, xa, out, bounds[i], bounds[i + 1], g, c)
                for i in range(n_work)]
        for f in futs:
            f.result()
        return out.view(M, B)

    def _tiles(self, M: int, B: int, chunk: int, device: torch.device) -> tuple[int, int]:
        """(members, states) per tile (see :meth:`evaluate_columns`)."""
        if device.type != "cpu":
            return M, (B if chunk <= 0 else min(int(chunk), B))
        width = max(self.hidden) + 1
        if chunk > 0:
            c = min(int(chunk), B)
        else:
            pieces = -(-B * width // (2 * TILE_FLOATS))
            c = -(-B // max(pieces, 1))
        g = max(1, min(M, round(TILE_FLOATS / (width * c))))
        return g, c

    @torch.inference_mode()  # also in a pool thread: the caller's inference tensors are written
    def _run(self, pk: _Packed, xa: torch.Tensor, out: torch.Tensor, k0: int, k1: int, g: int, c: int) -> None:
        """Members ``k0..k1-1`` of all columns of ``xa`` into ``out[k0:k1]`` ``(n, 1, B)``, tile by tile.

        A one-member tile is plain ``mm`` calls on per-member views made once at packing (at 5
        kernels per tile and ~80 tiles per pass, the Python work per call is a tenth of the pass)."""
        B = xa.shape[1]
        width = max(self.hidden) + 1
        g = min(g, k1 - k0)
        flat = [torch.empty(g * width * c, dtype=xa.dtype, device=xa.device) for _ in range(2)]
        rows = [h + 1 for h in self.hidden]
        out_rows = out.unbind(0)  # (1, B) each
        views: dict[tuple[int, int], list[tuple[torch.Tensor, torch.Tensor]]] = {}
        plain_relu = self.activation == "relu" and not self.layer_norm
        for s in range(0, B, c):
            e = min(s + c, B)
            n_c = e - s
            xc = xa if n_c == B else xa[:, s:e]
            for a in range(k0, k1, g):
                b = min(a + g, k1)
                n = b - a
                vv = views.get((n, n_c))
                if vv is None:  # per layer, (n, rows, c) and (n rows, c) views of its buffer
                    vv = []
                    for li, r in enumerate(rows):
                        f = flat[li % 2][: n * r * n_c]
                        vv.append((f.view(n, r, n_c), f.view(n * r, n_c)))
                    views[(n, n_c)] = vv
                if n == 1:
                    u = torch.mm(pk.member[0][a], xc, out=vv[0][1])
                    if plain_relu:
                        u.relu_()
                    else:
                        self._activate(pk, vv[0][0], 0, a, b)
                    for li in range(1, len(rows)):
                        u = torch.mm(pk.member[li][a], u, out=vv[li][1])
                        if plain_relu:
                            u.relu_()
                        else:
                            self._activate(pk, vv[li][0], li, a, b)
                    if n_c == B:
                        torch.mm(pk.member[-1][a], u, out=out_rows[a])
                    else:
                        out_rows[a][:, s:e] = torch.mm(pk.member[-1][a], u)
                    continue
                bv = [v3 for v3, _ in vv]
                torch.mm(pk.mats[0][a * rows[0] : b * rows[0]], xc, out=vv[0][1])
                u3 = bv[0]
                self._activate(pk, u3, 0, a, b)
                for li in range(1, len(rows)):
                    u3 = torch.bmm(pk.mats[li][a:b], u3, out=bv[li])
                    self._activate(pk, u3, li, a, b)
                if n_c == B:
                    torch.bmm(pk.mats[-1][a:b], u3, out=out[a:b])
                else:
                    out[a:b, :, s:e] = torch.bmm(pk.mats[-1][a:b], u3)

    def _activate(self, pk: _Packed, u: torch.Tensor, li: int, a: int, b: int) -> None:
        """In place: (LayerNorm and) the activation of hidden layer ``li`` on ``u`` ``(n, h + 1, c)``,
        keeping the constant row ``u[:, h]`` at 1."""
        h = u.shape[1] - 1
        if self.layer_norm:
            z = u[:, :h]
            var, mean = torch.var_mean(z, dim=1, keepdim=True, correction=0)
            g, beta = pk.ln[li]
            z.sub_(mean).mul_(torch.rsqrt(var.add_(_LN_EPS))).mul_(g[a:b]).add_(beta[a:b])
        if self.activation == "relu":
            u.relu_()  # relu(1) = 1: the whole block, contiguous
        else:
            _act(self.activation, u[:, :h], inplace=True)

    @torch.no_grad()
    def evaluate_states(self, x: torch.Tensor, chunk: int = 0, workers: int = 1) -> torch.Tensor:
        """Values ``(K, ...)`` of tray states ``(..., 24)`` through this ensemble's ``obs_set``."""
        if self.obs_set is None:
            raise InputError("this ensemble has no obs_set: call evaluate() on observations instead")
        return self.evaluate(observe(x, self.obs_set), chunk=chunk, workers=workers)

    def flops_per_state(self, members: int = 0) -> int:
        """FLOPs of one state through the first ``members`` members (0: all K): 2 per multiply-add
        of the network's weight matrices, every layer. Biases, activations, the normaliser and the
        fast path's constant units are not counted (the figure is the network's, not the kernel's)."""
        sizes = (self.D, *self.hidden, 1)
        M = self.K if members <= 0 else min(int(members), self.K)
        return 2 * M * sum(sizes[i] * sizes[i + 1] for i in range(len(sizes) - 1))

    def extra_repr(self) -> str:
        return (f"K={self.K}, D={self.D}, hidden={list(self.hidden)}, activation={self.activation}, "
                f"layer_norm={self.layer_norm}, obs_set={self.obs_set}")


def ensemble_timing(model: ValueEnsemble, B: int, chunk: int = 0, repeats: int = 20,
                    warmup: int = 3, workers: int = 1) -> dict[str, float]:
    """Median wall time of ``model.evaluate`` on ``B`` random states and the GFLOP/s it achieves."""
    dev = model.device
    x = torch.randn(B, model.D, device=dev, generator=None) * model.in_scale + model.in_shift
    ts = []
    for i in range(warmup + repeats):
        if dev.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        model.evaluate(x, chunk=chunk, workers=workers)
        if dev.type == "cuda":
            torch.cuda.synchronize()
        if i >= warmup:
            ts.append(time.perf_counter() - t0)
    med = float(np.median(ts))
    return {"B": float(B), "chunk": float(chunk), "ms": med * 1e3,
            "gflops": model.flops_per_state() * B / med / 1e9}


def ensemble_gflops(model: ValueEnsemble, B: int, chunk: int = 0, repeats: int = 20) -> float:
    """Achieved GFLOP/s of ``model.evaluate`` on ``B`` states (median of ``repeats`` runs)."""
    return ensemble_timing(model, B, chunk=chunk, repeats=repeats)["gflops"]
