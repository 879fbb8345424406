"""Offline training of the value ensemble (paper Eq. 1) and of the one-step cost ensemble.

Value target (``target='value'``), per member ``i``, on its own minibatch:

    L_i = mean_b ( c_b + gamma * (1 - done_b) * V_i^-(x'_b) - V_i(x_b) )^2

TD(0) semi-gradient: the bootstrap ``V_i^-`` gets no gradient. With ``target_tau >= 1`` (the
default) it is the *same* network evaluated under ``no_grad`` — what the paper's code did.
With ``target_tau < 1`` it is a Polyak-averaged copy updated after every step by
``phi^- <- (1 - tau) phi^- + tau phi``, steadier but slower to carry the sparse slip cost back
along an episode. Measured on the 10-episode x 50-state chain of ``test/test_learning.py``
(K = 8, 3,200 steps, lr 1e-3): same network max error of the ensemble mean 0.024; tau = 0.05:
0.010; tau = 0.005: 0.66 (not converged). The paper's choice is the default.

Threads: train with ONE torch thread on this 2-core machine. K = 80 x [32, 32], batch 256:
16-17 ms per step with 1 thread, 140 ms with 2 while anything else runs (measured side by
side); ``cvmpc train --threads`` defaults to 1.

Cost target (``target='cost'``, the ``mpc-learned-cost`` baseline): ``L_i = mean_b (C_i(x_b) - c_b)^2``.

Minibatches: each member draws its own ``batch_size`` indices uniformly with replacement from
the whole dataset every step — a ``(K, batch_size)`` index tensor from one seeded generator —
and all K members go through one batched pass. An epoch is ``ceil(T / batch_size)`` steps, so
each member sees about T samples per epoch. Losses are summed over members (each member's
gradient is independent of K), Adam per parameter (independent per member, as Adam is
element-wise).

Units: the network trains on ``c / out_scale`` with ``out_scale = max(c)`` (1 when the data has
no slip) so its outputs are O(1); reported losses are converted back to cost units squared.

Deterministic for a given seed on CPU (initialisation and sampling both come from the seed).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from cvmpc_ros.errors import ConfigError
from cvmpc_ros.learning.dataset import DatasetError, TransitionDataset
from cvmpc_ros.learning.ensemble import ACTIVATIONS, NORMALISERS, ValueEnsemble
from cvmpc_ros.learning.observations import OBS_SETS, check_obs_set, obs_dim, observe
from cvmpc_ros.yamlio import Fields, load_yaml

TARGETS = ("value", "cost")
KIND_OF_TARGET = {"value": "value_ensemble", "cost": "cost_ensemble"}


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Training settings (``config/learning.yaml``, section ``train``)."""

    obs_set: str = "rot"  #: observation set (observations.OBS_SETS)
    ensemble_size: int = 80  #: K
    hidden: tuple[int, ...] = (32, 32)  #: hidden layer sizes
    activation: str = "relu"  #: relu | silu | tanh
    layer_norm: bool = False  #: LayerNorm after each hidden layer (about 3x slower inference on CPU)
    target: str = "value"  #: value (Bellman, Eq. 1) | cost (one-step cost regression)
    gamma: float = 0.99  #: [-] discount per control step (0.02 s)
    epochs: int = 150  #: passes (ceil(T / batch_size) steps each)
    batch_size: int = 256  #: per member per step
    lr: float = 3e-4  #: Adam learning rate
    weight_decay: float = 0.0  #: Adam (L2) weight decay
    target_tau: float = 1.0  #: Polyak rate of the bootstrap target; >= 1: the same network under no_grad
    normaliser: str = "standard"  #: input normaliser: standard (mean/std) | minmax
    min_input_scale: float = 0.01  #: floor of the per-feature input scale (feature units)
    seed: int = 0  #: initialisation and sampling seed
    device: str = "cpu"  #: torch device

    def __post_init__(self) -> None:
        check_obs_set(self.obs_set)
        if self.target not in TARGETS:
            raise ConfigError(f"target must be one of {', '.join(TARGETS)}, got '{self.target}'", field="target")
        if self.activation not in ACTIVATIONS:
            raise ConfigError(f"activation must be one of {', '.join(ACTIVATIONS)}", field="activation")
        if self.normaliser not in NORMALISERS:
            raise ConfigError(f"normaliser must be one of {', '.join(NORMALISERS)}", field="normaliser")
        if not 0.0 <= self.gamma < 1.0:
            raise ConfigError(f"gamma must be in [0, 1), got {self.gamma}", field="gamma")
        for name in ("ensemble_size", "epochs", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"must be >= 1, got {getattr(self, name)}", field=name)
        if not self.hidden or any(int(h) < 1 for h in self.hidden):
            raise ConfigError(f"hidden sizes must be >= 1, got {list(self.hidden)}", field="hidden")
        if not (self.lr > 0 and self.target_tau > 0 and self.min_input_scale > 0 and self.weight_decay >= 0):
            raise ConfigError("lr, target_tau, min_input_scale must be > 0 and weight_decay >= 0")

    @property
    def kind(self) -> str:
        return KIND_OF_TARGET[self.target]

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        return d


def load_train_config(path: str | Path | None = None) -> TrainConfig:
    """The ``train`` section of ``config/learning.yaml`` (or of ``path``) as a :class:`TrainConfig`."""
    if path is None:
        from cvmpc_ros.paths import config_dir

        path = config_dir() / "learning.yaml"
    data = load_yaml(path)
    f = Fields(data, path).sub("train")
    known = {fl.name for fl in dataclasses.fields(TrainConfig)}
    for key in f.data:
        if key not in known:
            raise ConfigError(f"unknown field; known: {', '.join(sorted(known))}", path=path, field=f"train.{key}")
    d = TrainConfig()
    kw: dict[str, Any] = {}
    if f.has("hidden"):
        raw = f.raw("hidden")
        if not isinstance(raw, list) or not raw or any(isinstance(h, bool) or not isinstance(h, int) for h in raw):
            raise ConfigError(f"expected a list of integers, got {raw!r}", path=path, field="train.hidden")
        kw["hidden"] = tuple(raw)
    for key in ("obs_set", "activation", "target", "normaliser", "device"):
        if f.has(key):
            kw[key] = f.str(key, choices={"obs_set": OBS_SETS, "activation": ACTIVATIONS, "target": TARGETS,
                                          "normaliser": NORMALISERS}.get(key))
    for key in ("ensemble_size", "epochs", "batch_size", "seed"):
        if f.has(key):
            kw[key] = f.int(key, ge=0 if key == "seed" else 1)
    for key in ("gamma", "lr", "weight_decay", "target_tau", "min_input_scale"):
        if f.has(key):
            kw[key] = f.float(key, ge=0.0)
    if f.has("layer_norm"):
        kw["layer_norm"] = f.bool("layer_norm")
    try:
        return dataclasses.replace(d, **kw)
    except ConfigError as exc:
        raise ConfigError(str(exc), path=path) from exc


class EpochReport(NamedTuple):
    """What the progress callback receives after every epoch."""

    epoch: int  #: 1-based
    epochs: int
    loss: float  #: mean over members of the epoch's mean loss [cost units^2]
    loss_per_member: np.ndarray  #: (K,)
    elapsed_s: float  #: since training began


class TrainResult(NamedTuple):
    model: ValueEnsemble
    history: np.ndarray  #: (epochs, K) per-epoch mean loss of each member [cost units^2]
    config: TrainConfig  #: the settings actually used
    dataset_sha256: str
    wall_s: float  #: training wall time (without normaliser fitting)
    steps: int  #: optimiser steps


def train_value_ensemble(
    dataset: TransitionDataset,
    obs_set: str | None = None,
    K: int | None = None,
    gamma: float | None = None,
    epochs: int | None = None,
    batch_size: int | None = None,
    lr: float | None = None,
    hidden: Sequence[int] | None = None,
    seed: int | None = None,
    device: str | None = None,
    target: str | None = None,
    *,
    config: TrainConfig | None = None,
    progress: Callable[[EpochReport], None] | None = None,
    **overrides: Any,
) -> TrainResult:
    """Fit a K-member ensemble on ``dataset``; arguments left ``None`` come from ``config``
    (default :class:`TrainConfig`); ``overrides`` are further TrainConfig fields.

    Raises:
        DatasetError: the dataset is empty.
        ConfigError: bad settings.
    """
    cfg = config or TrainConfig()
    given: dict[str, Any] = {
        "obs_set": obs_set, "ensemble_size": K, "gamma": gamma, "epochs": epochs, "batch_size": batch_size,
        "lr": lr, "hidden": None if hidden is None else tuple(int(h) for h in hidden), "seed": seed,
        "device": device, "target": target}
    unknown = set(overrides) - {f.name for f in dataclasses.fields(TrainConfig)}
    if unknown:
        raise ConfigError(f"unknown training settings: {', '.join(sorted(unknown))}")
    cfg = dataclasses.replace(cfg, **{k: v for k, v in given.items() if v is not None}, **overrides)
    if len(dataset) == 0:
        raise DatasetError("the dataset holds no transitions: nothing to train on")
    dev = torch.device(cfg.device)
    T = len(dataset)
    Kn = cfg.ensemble_size

    obs = observe(dataset.x, cfg.obs_set).astype(np.float32)
    obs_next = observe(dataset.x_next, cfg.obs_set).astype(np.float32)
    c_max = float(np.max(dataset.c)) if T else 0.0
    out_scale = c_max if c_max > 0 else 1.0
    model = ValueEnsemble(obs_dim(cfg.obs_set), Kn, cfg.hidden, cfg.activation, cfg.layer_norm, cfg.seed,
                          obs_set=cfg.obs_set)
    model.fit_normaliser(obs, cfg.normaliser, cfg.min_input_scale, out_scale=out_scale)
    model.to(dev)

    with torch.no_grad():
        U = model.normalise_input(torch.as_tensor(obs, device=dev))
        U_next = model.normalise_input(torch.as_tensor(obs_next, device=dev))
    Cn = torch.as_tensor(dataset.c, device=dev) / out_scale
    not_done = torch.as_tensor(~dataset.done, device=dev).to(U.dtype)

    use_target_copy = cfg.target == "value" and cfg.target_tau < 1.0
    target_net = copy.deepcopy(model).requires_grad_(False) if use_target_copy else None
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    gen = torch.Generator(device=dev).manual_seed(int(cfg.seed) + 7919)
    steps_per_epoch = max(1, math.ceil(T / cfg.batch_size))
    history = np.zeros((cfg.epochs, Kn))
    t0 = time.perf_counter()
    steps = 0
    for ep in range(cfg.epochs):
        acc = torch.zeros(Kn, device=dev, dtype=torch.float64)
        for _ in range(steps_per_epoch):
            idx = torch.randint(0, T, (Kn, cfg.batch_size), generator=gen, device=dev)
            v = model.net(U[idx])  # (K, b)
            if cfg.target == "value":
                with torch.no_grad():
                    boot = (target_net or model).net(U_next[idx])
                    y = Cn[idx] + cfg.gamma * not_done[idx] * boot
            else:
                y = Cn[idx]
            per_member = ((y - v) ** 2).mean(dim=1)
            opt.zero_grad(set_to_none=True)
            per_member.sum().backward()
            opt.step()
            if target_net is not None:
                with torch.no_grad():
                    for pt, p in zip(target_net.parameters(), model.parameters(), strict=True):
                        pt.lerp_(p, cfg.target_tau)
            acc += per_member.detach().to(torch.float64)
            steps += 1
        loss_k = (acc / steps_per_epoch).cpu().numpy() * out_scale**2
        history[ep] = loss_k
        if progress is not None:
            progress(EpochReport(ep + 1, cfg.epochs, float(loss_k.mean()), loss_k, time.perf_counter() - t0))
    wall = time.perf_counter() - t0
    model.eval()
    return TrainResult(model, history, cfg, dataset.sha256(), wall, steps)


def ensemble_summary(model: ValueEnsemble, dataset: TransitionDataset, chunk: int = 512) -> dict[str, float]:
    """Mean value and mean across-member std on the dataset's states, and on its slip transitions."""
    dev = model.device
    vals = model.evaluate_states(torch.as_tensor(dataset.x, device=dev), chunk=chunk)  # (K, T)
    mean, std = vals.mean(0), vals.std(0)
    out = {"value_mean": float(mean.mean()), "value_max": float(mean.max()), "member_std_mean": float(std.mean())}
    slip = torch.as_tensor(dataset.c > 0, device=dev)
    if bool(slip.any()):
        out["value_mean_at_slip"] = float(mean[slip].mean())
    return out
