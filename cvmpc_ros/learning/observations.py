"""The tray state vector every learning component shares, and the value functions' observations.

A tray state per time step is 24 numbers, world frame (``world`` = ``panda_link0``), at the
tray origin — the layout of :class:`cvmpc_ros.robot.kinematics.TrayState` flattened:

======  =========  ======================================================
slice   name       meaning
======  =========  ======================================================
0:3     ``p``      position [m]
3:12    ``R``      rotation world <- tray, row-major (R[0,0], R[0,1], ... R[2,2]) [-]
12:15   ``v``      linear velocity [m/s]
15:18   ``w``      angular velocity [rad/s]
18:21   ``a``      classical linear acceleration [m/s^2]
21:24   ``alpha``  angular acceleration [rad/s^2]
======  =========  ======================================================

Observation sets (the paper's ablation, DESIGN.md), in this feature order:

- ``full`` = [p, v, a, R] (18)
- ``vel_acc_rot`` = [v, a, R] (15)
- ``vel_acc`` = [v, a] (6)
- ``rot`` = R (9)

:func:`observe` is a single gather along the last axis with an index precomputed per set (and
cached per torch device), so the MPC can call it on all N*H rollout states every step.
"""

from __future__ import annotations

from typing import Any, overload

import numpy as np
import torch

from cvmpc_ros.errors import InputError, NotFoundError

STATE_DIM = 24  #: length of the tray state vector

#: Named slices of the 24-vector.
P = slice(0, 3)
R = slice(3, 12)
V = slice(12, 15)
W = slice(15, 18)
A = slice(18, 21)
ALPHA = slice(21, 24)

_PARTS: dict[str, slice] = {"p": P, "R": R, "v": V, "w": W, "a": A, "alpha": ALPHA}

#: Observation set name -> the state parts it holds, in feature order.
OBS_PARTS: dict[str, tuple[str, ...]] = {
    "full": ("p", "v", "a", "R"),
    "vel_acc_rot": ("v", "a", "R"),
    "vel_acc": ("v", "a"),
    "rot": ("R",),
}
OBS_SETS: tuple[str, ...] = tuple(OBS_PARTS)

#: Observation set name -> indices into the 24-vector (numpy, int64).
OBS_INDEX: dict[str, np.ndarray] = {
    name: np.concatenate([np.arange(STATE_DIM)[_PARTS[p]] for p in parts]).astype(np.int64)
    for name, parts in OBS_PARTS.items()
}

_TORCH_INDEX: dict[tuple[str, str], torch.Tensor] = {}


def check_obs_set(obs_set: str) -> str:
    """``obs_set`` if it is a known observation set, else a NotFoundError listing them."""
    if obs_set not in OBS_INDEX:
        raise NotFoundError("observation set", str(obs_set), list(OBS_SETS))
    return obs_set


def obs_dim(obs_set: str) -> int:
    """Number of features of an observation set."""
    return int(OBS_INDEX[check_obs_set(obs_set)].shape[0])


def feature_names(obs_set: str) -> list[str]:
    """Names of the features of ``obs_set``, e.g. ``['R00', 'R01', ...]`` or ``['vx', ...]``."""
    names = []
    for part in OBS_PARTS[check_obs_set(obs_set)]:
        if part == "R":
            names += [f"R{i}{j}" for i in range(3) for j in range(3)]
        else:
            names += [f"{part}{c}" for c in "xyz"]
    return names


def obs_index(obs_set: str, device: torch.device | str = "cpu") -> torch.Tensor:
    """The index tensor of ``obs_set`` on ``device`` (cached: no host-to-device copy per call)."""
    dev = torch.device(device)
    key = (check_obs_set(obs_set), str(dev))
    idx = _TORCH_INDEX.get(key)
    if idx is None:
        idx = torch.as_tensor(OBS_INDEX[obs_set], device=dev)
        _TORCH_INDEX[key] = idx
    return idx


@overload
def observe(x: torch.Tensor, obs_set: str) -> torch.Tensor: ...
@overload
def observe(x: np.ndarray, obs_set: str) -> np.ndarray: ...


def observe(x: torch.Tensor | np.ndarray, obs_set: str) -> torch.Tensor | np.ndarray:
    """The observation ``(..., D)`` of tray states ``x`` ``(..., 24)`` (torch on any device, or numpy).

    Raises:
        NotFoundError: unknown ``obs_set``.
        InputError: the last axis of ``x`` is not 24 long.
    """
    if x.shape[-1] != STATE_DIM:
        raise InputError(f"tray states must have {STATE_DIM} numbers on the last axis, got shape {tuple(x.shape)}")
    if isinstance(x, torch.Tensor):
        return x.index_select(-1, obs_index(obs_set, x.device))
    return np.take(np.asarray(x), OBS_INDEX[check_obs_set(obs_set)], axis=-1)


def observe_columns(tray: Any, obs_set: str, out: torch.Tensor) -> torch.Tensor:
    """Write the observation of tray states features-first: ``out[f, ...]`` = feature ``f``.

    ``tray`` is anything with the fields of a :class:`~cvmpc_ros.robot.kinematics.TrayState`
    (``p, v, w, a, alpha`` ``(..., 3)``, ``R`` ``(..., 3, 3)``); ``out`` is ``(D', ...)`` with
    ``D' >= D`` rows and the trays' batch shape after them (rows from D on are left as they are, e.g.
    the constant-one row of :meth:`ValueEnsemble.input_columns`). One strided copy per part, no
    gather: the batched kinematics keeps its states last, so each copy reads contiguous memory.
    Returns ``out``.
    """
    row = 0
    for part in OBS_PARTS[check_obs_set(obs_set)]:
        x = getattr(tray, part)
        if part == "R":  # rows R00, R01, ... (row-major)
            out[row : row + 9].view(3, 3, *x.shape[:-2]).copy_(x.movedim((-2, -1), (0, 1)))
            row += 9
        else:
            out[row : row + 3].copy_(x.movedim(-1, 0))
            row += 3
    return out


def state_from_tray(
    p: torch.Tensor, R: torch.Tensor, v: torch.Tensor, w: torch.Tensor, a: torch.Tensor, alpha: torch.Tensor
) -> torch.Tensor:
    """The 24-vector ``(..., 24)`` from the parts of a :class:`~cvmpc_ros.robot.kinematics.TrayState`.

    ``p, v, w, a, alpha`` are ``(..., 3)``, ``R`` is ``(..., 3, 3)`` (flattened row-major).
    """
    lead = p.shape[:-1]
    return torch.cat([p, R.reshape(*lead, 9), v, w, a, alpha], dim=-1)


def state_from_tray_numpy(
    p: np.ndarray, R: np.ndarray, v: np.ndarray, w: np.ndarray, a: np.ndarray, alpha: np.ndarray
) -> np.ndarray:
    """:func:`state_from_tray` for numpy arrays (e.g. decoded from a bag)."""
    p = np.asarray(p)
    lead = p.shape[:-1]
    return np.concatenate(
        [p, np.asarray(R).reshape(*lead, 9), np.asarray(v), np.asarray(w), np.asarray(a), np.asarray(alpha)], axis=-1
    )


def split_state(x: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Inverse of :func:`state_from_tray`: ``(p, R (..., 3, 3), v, w, a, alpha)``."""
    lead = x.shape[:-1]
    return (x[..., P], x[..., R].reshape(*lead, 3, 3), x[..., V], x[..., W], x[..., A], x[..., ALPHA])
