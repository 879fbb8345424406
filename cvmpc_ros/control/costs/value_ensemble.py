"""The conservative ensemble return of CV-MPC (paper Eq. 2).

For every rollout n and ensemble member i:

    G_i(n) = sum_h gamma^h V_i(x_{n,h})                         (each member's own H-step return)
    ISP:  G_pess(n) = log sum_i exp(G_i(n) / lambda)            (initial-state pessimism, default)
    PWP:  G_pess(n) = sum_h gamma^h log sum_i exp(V_i(x_{n,h}) / lambda)   (point-wise, the ablation)

The return belongs to the whole rollout, so the term puts ``weight * G_pess`` on the first step
(the optimizer's discount is 1 there) and zero on the others. With ``target: cost`` models (the
``mpc-learned-cost`` baseline) V is the learned one-step cost instead of the value.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.errors import ConfigError
from cvmpc_ros.learning.ensemble import ValueEnsemble
from cvmpc_ros.learning.observations import observe_columns
from cvmpc_ros.yamlio import check_ranges, ranged

PESSIMISM = ("isp", "pwp")


@dataclass(frozen=True)
class ValueEnsembleCostConfig:
    weight: float = ranged(1.0, ge=0.0)  #: [-] on G_pess
    lam: float = ranged(20.0, gt=0.0)  #: [cost] pessimism temperature lambda (divides the returns)
    members: int = ranged(0, ge=0)  #: [-] first K members used (0: all of the model's)
    pessimism: str = "isp"  #: 'isp' (paper default) or 'pwp' (ablation)
    #: [-] discount of the H-step return, in (0, 1] like any discount (0: the model's training gamma)
    gamma: float = ranged(0.0, ge=0.0, le=1.0)
    stride: int = ranged(1, ge=1)  #: [-] query V at every stride-th horizon step, weighted by stride (cost / stride)
    #: [-] states per tile of the ensemble pass (0: all, split so that the members per tile keep
    #: a tile's activations in cache; ValueEnsemble.evaluate_columns)
    chunk: int = ranged(0, ge=0)
    model: str = ""  #: model path ('' = the shipped default)
    obs: str = ""  #: the observation set the controller expects ('' = whatever the model has)
    kind: str = "value_ensemble"  #: the model kind: 'value_ensemble' or 'cost_ensemble'
    #: [-] threads for the ensemble pass only, each running torch single-threaded on its share of
    #: the members (0: as many as the process's torch threads; 1: in the caller, on its torch
    #: threads). The MPC's many small kernels run fastest on 1 thread, the ensemble on every core.
    threads: int = ranged(0, ge=0)


class ValueEnsembleCost:
    """Weighted pessimistic ensemble return on the rollout's tray states (see module docstring).

    Args:
        cfg: the term's settings (validated here; errors name the field).
        model: the trained ensemble (its obs_set decides the observation).
        horizon_dt: (H,) step lengths, only for their count.
        train_gamma: the discount the model was trained with (used when ``cfg.gamma`` is 0).
    """

    name: ClassVar[str] = "value_ensemble"
    needs_jacobian: ClassVar[bool] = False

    def __init__(self, cfg: ValueEnsembleCostConfig, model: ValueEnsemble, horizon: int, train_gamma: float,
                 device: torch.device, dtype: torch.dtype):
        if not cfg.lam > 0:
            raise ConfigError(f"lambda must be > 0, got {cfg.lam}", field="value_ensemble.lam")
        if cfg.pessimism not in PESSIMISM:
            raise ConfigError(f"'{cfg.pessimism}' is not one of {', '.join(PESSIMISM)}",
                              field="value_ensemble.pessimism")
        if cfg.stride < 1:
            raise ConfigError(f"must be >= 1, got {cfg.stride}", field="value_ensemble.stride")
        if model.obs_set is None:
            raise ConfigError("the model has no observation set", field="value_ensemble.model")
        if cfg.obs and cfg.obs != model.obs_set:
            raise ConfigError(f"the controller expects observations '{cfg.obs}' but the model was trained on "
                              f"'{model.obs_set}'", field="value_ensemble.obs")
        check_ranges(cfg, None, "value_ensemble.")  # the declared ranges, for a config not read from a file
        if cfg.members < 0 or cfg.members > model.K:
            raise ConfigError(f"K = {cfg.members} members asked for, the model has {model.K}",
                              field="value_ensemble.members")
        self.cfg = cfg
        self.K = cfg.members or model.K
        self.model = model.to(device=device, dtype=dtype).eval()
        self.model.packed()  # the inference weights, built now rather than in the first step
        gamma = cfg.gamma if cfg.gamma > 0 else train_gamma
        steps = torch.arange(0, horizon, cfg.stride, device=device)
        self._steps = steps  # (Hs,) the queried horizon steps
        # Each queried step stands for the ``stride`` steps up to the next one (a Riemann sum of
        # the full return), so the term keeps its scale whatever the stride.
        self._disc = (cfg.stride * gamma ** steps.to(dtype)).to(dtype)  # (Hs,)
        self._inv_lam = 1.0 / cfg.lam
        self._combine = self._isp if cfg.pessimism == "isp" else self._pwp
        self._cols: torch.Tensor | None = None  # the (D + 1, N Hs) observation columns, reused
        self.obs_set = model.obs_set
        self.horizon = horizon

    def columns(self, traj: RolloutTrajectory) -> torch.Tensor:
        """(D + 1, N, Hs) the observations of the queried steps, features first, last row ones
        (the layout of ValueEnsemble.evaluate_columns), written into a buffer kept between calls."""
        t = traj.tray
        N = t.p.shape[0]
        Hs = self._steps.shape[0]
        cols = self._cols
        if cols is None or cols.shape[1] != N * Hs or cols.dtype != self.model.in_shift.dtype:
            cols = self._cols = self.model.input_columns(N * Hs)
        view = cols.view(-1, N, Hs)
        s = self.cfg.stride
        sub = t if s == 1 else t._replace(**{f: getattr(t, f)[:, ::s] for f in t._fields})  # views, no copy
        observe_columns(sub, self.obs_set, view)
        return view

    @property
    def workers(self) -> int:
        """Threads of the ensemble pass (``threads``, or the process's torch threads when 0)."""
        return self.cfg.threads or torch.get_num_threads()

    def ensemble_pass(self, cols: torch.Tensor) -> torch.Tensor:
        """(K, ...) the K members' values of the columns ``cols`` ``(D + 1, ...)`` (:meth:`columns`)."""
        v = self.model.evaluate_columns(cols.reshape(cols.shape[0], -1), chunk=self.cfg.chunk, members=self.K,
                                        workers=self.workers)
        return v.view(self.K, *cols.shape[1:])

    def values(self, traj: RolloutTrajectory) -> torch.Tensor:
        """(K, N, Hs) member values at the queried steps."""
        return self.ensemble_pass(self.columns(traj))

    def _isp(self, v: torch.Tensor) -> torch.Tensor:
        G = torch.mv(v.reshape(-1, v.shape[-1]), self._disc).view(v.shape[:-1])  # (K, N)
        return torch.logsumexp(G * self._inv_lam, dim=0)

    def _pwp(self, v: torch.Tensor) -> torch.Tensor:
        return torch.mv(torch.logsumexp(v * self._inv_lam, dim=0), self._disc)

    def pessimistic_return(self, traj: RolloutTrajectory) -> torch.Tensor:
        """(N,) G_pess of each rollout."""
        return self._combine(self.values(traj))

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        g = self.pessimistic_return(traj)
        out = torch.zeros(g.shape[0], self.horizon, dtype=g.dtype, device=g.device)
        out[:, 0] = self.cfg.weight * g
        return out
