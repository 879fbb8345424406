"""Labelled transitions ``(x, c, x', done)`` of tray states, and their ``.npz`` file.

Labelling convention (paper Sec. IV, "Demonstration Data"; DESIGN.md):

- Each episode is a sequence of tray states ``x_0 .. x_{T-1}`` (24-vectors,
  :mod:`cvmpc_ros.learning.observations`) sampled at the control rate; its transitions are the
  consecutive pairs ``(x_t, x_{t+1})``, ``t = 0 .. T-2``.
- **Slip episode**: ``slip_index = k`` names the transition whose *next* state ``x_{k+1}`` is the
  first one where the object's slip crossed 2 cm (or where the operator pressed ``mark_slip``).
  That transition gets ``c = c_friction`` and ``done = True``; the episode ends there (the
  demonstration is terminated at the slip, paper Sec. IV), so all later states are dropped.
  The learned value is then ``V(x_t) = gamma^(k - t) * c_friction`` along the slip episode.
- **Successful episode**: ``c = 0`` on every transition, and the last one is ``done = True``.
  A successful episode ends at rest at the goal; we treat that as absorbing with zero future
  cost, so ``V(x_{T-1}) = 0`` is pinned instead of bootstrapped from the network's guess at a
  state that has no outgoing transition of its own. (Bootstrapping it would converge to the
  same fixed point ``V = gamma V = 0`` for a truly stationary end state, but slower and only
  through generalisation.) Every other transition has ``done = False`` and is bootstrapped.

So ``c`` is non-zero only on ``done`` transitions of slip episodes, and every episode ends in
exactly one ``done``.

File format: one ``.npz`` (written and read with ``allow_pickle=False``) holding the arrays
``x`` (T, 24) float32, ``c`` (T,) float32, ``x_next`` (T, 24) float32, ``done`` (T,) bool,
``episode`` (T,) int32 and ``metadata``, a 0-d unicode array holding a JSON object (``schema``,
``source``, ``c_friction``, ``n_episodes``, ``n_slips``, ``control_dt`` [s], plus any extra
keys the writer adds).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cvmpc_ros.errors import CvmpcError
from cvmpc_ros.learning.observations import STATE_DIM

SCHEMA = "cvmpc_ros.transitions/1"
_ARRAYS = ("x", "c", "x_next", "done", "episode")
REQUIRED_METADATA = ("source", "c_friction", "n_episodes", "n_slips", "control_dt")


class DatasetError(CvmpcError):
    """A transition dataset is missing, unreadable, malformed or empty (the message names the file)."""


class EpisodeTransitions(NamedTuple):
    """The transitions of one episode (see the module docstring for the labels)."""

    x: np.ndarray  #: (T, 24) float32 state
    c: np.ndarray  #: (T,) float32 cost label of the transition
    x_next: np.ndarray  #: (T, 24) float32 next state
    done: np.ndarray  #: (T,) bool: the episode ends with this transition
    slipped: bool  #: the episode ended in a slip


def transitions_from_episode(
    states: np.ndarray, slip_index: int | None, c_friction: float = 1.0
) -> EpisodeTransitions:
    """Transitions of one episode from its tray states ``(T, 24)``.

    Args:
        states: tray states at the control rate, ``T >= 2``, finite.
        slip_index: index ``k`` of the transition ``(x_k, x_{k+1})`` whose next state is the first
            slipped one (``0 <= k <= T-2``); ``None`` for a successful episode.
        c_friction: the slip cost (> 0).

    Raises:
        DatasetError: bad shape, too few states, non-finite values, ``slip_index`` out of range.
    """
    s = np.asarray(states, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != STATE_DIM:
        raise DatasetError(f"episode states must be (T, {STATE_DIM}), got shape {s.shape}")
    if s.shape[0] < 2:
        raise DatasetError(f"an episode needs at least 2 states to make a transition, got {s.shape[0]}")
    if not np.all(np.isfinite(s)):
        raise DatasetError("episode states contain NaN or inf")
    if not (np.isfinite(c_friction) and c_friction > 0):
        raise DatasetError(f"c_friction must be a finite number > 0, got {c_friction}")
    n = s.shape[0] - 1
    if slip_index is not None:
        k = int(slip_index)
        if not 0 <= k < n:
            raise DatasetError(f"slip_index {k} out of range 0..{n - 1} for an episode of {n + 1} states")
        n = k + 1
    x = s[:n].astype(np.float32)
    x_next = s[1 : n + 1].astype(np.float32)
    c = np.zeros(n, dtype=np.float32)
    done = np.zeros(n, dtype=bool)
    done[-1] = True
    if slip_index is not None:
        c[-1] = np.float32(c_friction)
    return EpisodeTransitions(x, c, x_next, done, slip_index is not None)


@dataclasses.dataclass(frozen=True, eq=False)
class TransitionDataset:
    """Labelled transitions of many episodes; see the module docstring for the conventions."""

    x: np.ndarray  #: (T, 24) float32
    c: np.ndarray  #: (T,) float32 cost label
    x_next: np.ndarray  #: (T, 24) float32
    done: np.ndarray  #: (T,) bool
    episode: np.ndarray  #: (T,) int32 episode id (0-based, in recording order)
    metadata: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        _validate(self.x, self.c, self.x_next, self.done, self.episode, where="dataset")

    def __len__(self) -> int:
        return int(self.x.shape[0])

    @property
    def n_episodes(self) -> int:
        return int(np.unique(self.episode).size)

    @property
    def n_slips(self) -> int:
        return int(np.unique(self.episode[self.c > 0]).size)

    def sha256(self) -> str:
        """Content hash: the five arrays (dtype, shape and bytes, in a fixed order) and the metadata
        as canonical JSON. Equal data gives equal hashes whatever file it was read from."""
        h = hashlib.sha256()
        for name in _ARRAYS:
            a = np.ascontiguousarray(getattr(self, name))
            h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
            h.update(a.tobytes())
        h.update(json.dumps(self.metadata, sort_keys=True, separators=(",", ":")).encode())
        return h.hexdigest()

    def save(self, path: str | os.PathLike[str], *, allow_empty: bool = False) -> Path:
        """Write the dataset to ``path`` (``.npz`` is appended if missing); returns the path.

        Raises:
            DatasetError: the dataset is empty (unless ``allow_empty``) or the file can't be written.
        """
        p = Path(path)
        if p.suffix != ".npz":
            p = p.with_name(p.name + ".npz")
        if len(self) == 0 and not allow_empty:
            raise DatasetError(f"refusing to write an empty dataset to {p}")
        meta = {"schema": SCHEMA, **self.metadata}
        tmp = p.with_name(p.name + ".tmp.npz")
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            np.savez(
                tmp,
                allow_pickle=False,
                metadata=np.array(json.dumps(meta, sort_keys=True)),
                **{name: getattr(self, name) for name in _ARRAYS},
            )
            os.replace(tmp, p)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise DatasetError(f"cannot write dataset {p}: {exc}") from exc
        return p

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, allow_empty: bool = False) -> TransitionDataset:
        """Read a dataset written by :meth:`save`.

        Raises:
            DatasetError: the file is missing, not a dataset, malformed, or empty (unless ``allow_empty``).
        """
        p = Path(path)
        if not p.is_file():
            raise DatasetError(f"dataset file {p} does not exist")
        try:
            with np.load(p, allow_pickle=False) as z:
                missing = [k for k in (*_ARRAYS, "metadata") if k not in z.files]
                if missing:
                    raise DatasetError(f"{p} is not a cvmpc transition dataset: missing {', '.join(missing)}")
                arrays = {k: z[k] for k in _ARRAYS}
                meta_raw = z["metadata"]
        except DatasetError:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
            raise DatasetError(f"{p} is not a readable .npz dataset: {exc}") from exc
        try:
            if meta_raw.shape != () or meta_raw.dtype.kind != "U":
                raise ValueError("metadata is not a JSON string")
            meta = json.loads(str(meta_raw))
            if not isinstance(meta, dict):
                raise ValueError("metadata is not a JSON object")
        except ValueError as exc:
            raise DatasetError(f"{p}: bad metadata: {exc}") from exc
        schema = meta.pop("schema", None)
        if schema != SCHEMA:
            raise DatasetError(f"{p}: unsupported dataset schema {schema!r}, expected {SCHEMA!r}")
        lacking = [k for k in REQUIRED_METADATA if k not in meta]
        if lacking:
            raise DatasetError(f"{p}: metadata lacks {', '.join(lacking)}")
        try:
            ds = cls(**arrays, metadata=meta)
        except DatasetError as exc:
            raise DatasetError(f"{p}: {exc}") from exc
        if len(ds) == 0 and not allow_empty:
            raise DatasetError(f"dataset {p} holds no transitions")
        return ds

    def summary(self) -> str:
        """One line: transitions, episodes, slips, source."""
        return (
            f"{len(self)} transitions, {self.n_episodes} episodes, {self.n_slips} slips"
            f" (source: {self.metadata.get('source', '?')})"
        )


def _validate(x: Any, c: Any, x_next: Any, done: Any, episode: Any, *, where: str) -> None:
    arrs = {"x": x, "c": c, "x_next": x_next, "done": done, "episode": episode}
    for name, a in arrs.items():
        if not isinstance(a, np.ndarray):
            raise DatasetError(f"{where}: '{name}' must be a numpy array, got {type(a).__name__}")
    want = {"x": np.float32, "c": np.float32, "x_next": np.float32, "done": np.bool_, "episode": np.int32}
    for name, dt in want.items():
        if arrs[name].dtype != dt:
            raise DatasetError(f"{where}: '{name}' must be {np.dtype(dt).name}, got {arrs[name].dtype}")
    T = x.shape[0] if x.ndim >= 1 else -1
    for name in ("x", "x_next"):
        if arrs[name].shape != (T, STATE_DIM):
            raise DatasetError(f"{where}: '{name}' must be (T, {STATE_DIM}), got {arrs[name].shape}")
    for name in ("c", "done", "episode"):
        if arrs[name].shape != (T,):
            raise DatasetError(f"{where}: '{name}' must be ({T},), got {arrs[name].shape}")
    for name in ("x", "c", "x_next"):
        if not np.all(np.isfinite(arrs[name])):
            raise DatasetError(f"{where}: '{name}' contains NaN or inf")


def concatenate(
    episodes: Sequence[EpisodeTransitions],
    *,
    source: str,
    c_friction: float,
    control_dt: float,
    extra_metadata: Mapping[str, Any] | None = None,
) -> TransitionDataset:
    """One dataset from per-episode transitions (episode ids 0.. in the given order).

    Args:
        episodes: from :func:`transitions_from_episode`.
        source: where the data came from (e.g. the bag directory), stored in the metadata.
        c_friction: the slip cost used for labelling.
        control_dt: [s] time between consecutive states.
        extra_metadata: further JSON-serialisable metadata (e.g. per-bag names).
    """
    if episodes:
        x = np.concatenate([e.x for e in episodes]).astype(np.float32, copy=False)
        c = np.concatenate([e.c for e in episodes]).astype(np.float32, copy=False)
        x_next = np.concatenate([e.x_next for e in episodes]).astype(np.float32, copy=False)
        done = np.concatenate([e.done for e in episodes]).astype(bool, copy=False)
        episode = np.concatenate([np.full(len(e.c), i, dtype=np.int32) for i, e in enumerate(episodes)])
    else:
        x = np.zeros((0, STATE_DIM), np.float32)
        x_next = np.zeros((0, STATE_DIM), np.float32)
        c = np.zeros(0, np.float32)
        done = np.zeros(0, bool)
        episode = np.zeros(0, np.int32)
    meta: dict[str, Any] = {
        "source": str(source),
        "c_friction": float(c_friction),
        "n_episodes": len(episodes),
        "n_slips": int(sum(bool(e.slipped) for e in episodes)),
        "control_dt": float(control_dt),
    }
    if extra_metadata:
        clash = set(extra_metadata) & (set(meta) | {"schema"})
        if clash:
            raise DatasetError(f"extra metadata may not redefine {', '.join(sorted(clash))}")
        meta.update(extra_metadata)
    try:
        json.dumps(meta)
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"metadata is not JSON-serialisable: {exc}") from exc
    return TransitionDataset(x, c, x_next, done, episode, meta)



def synthetic_chain(
    n_episodes: int = 10,
    length: int = 50,
    slip_fraction: float = 0.5,
    c_friction: float = 1.0,
    control_dt: float = 0.02,
    seed: int = 0,
) -> TransitionDataset:
    """A synthetic dataset with a known value function, for tests and benchmarks.

    Episode ``e`` moves the tray in a straight line at constant speed along a direction ``d_e``
    in the horizontal plane, from ``0.1 d_e`` to ``0.6 d_e`` [m] over ``length`` states, without
    rotation. Slip episodes (the first ``round(slip_fraction * n_episodes)``) head into the
    half-plane ``x > 0`` and slip on their last transition; the others head into ``x < 0`` and
    succeed. So the state (position) tells the episode type and the progress, and along a slip
    episode ``V(x_t) = gamma^(length - 2 - t) * c_friction``; along a successful one ``V = 0``.
    """
    rng = np.random.default_rng(seed)
    n_slip = round(slip_fraction * n_episodes)
    eps = []
    s = np.linspace(0.1, 0.6, length)
    speed = 0.5 / ((length - 1) * control_dt)
    for e in range(n_episodes):
        ang = rng.uniform(-np.pi / 3, np.pi / 3) + (0.0 if e < n_slip else np.pi)
        d = np.array([np.cos(ang), np.sin(ang), 0.0])
        states = np.zeros((length, STATE_DIM))
        states[:, 0:3] = s[:, None] * d + np.array([0.4, 0.0, 0.3])
        states[:, 3:12] = np.eye(3).reshape(9)
        states[:, 12:15] = speed * d
        eps.append(transitions_from_episode(states, length - 2 if e < n_slip else None, c_friction))
    return concatenate(eps, source=f"synthetic_chain(seed={seed})", c_friction=c_friction, control_dt=control_dt)
