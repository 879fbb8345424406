"""A trained ensemble on disk: ``MODEL/model.safetensors`` (weights) + ``MODEL/model.json`` (metadata).

Never pickle: the weights are a safetensors file; the metadata is plain JSON::

    {
      "schema": "cvmpc_ros.model/1",
      "kind": "value_ensemble" | "cost_ensemble",
      "obs_set": "rot", "obs_dim": 9, "K": 80, "gamma": 0.99,
      "hidden": [32, 32], "activation": "relu", "layer_norm": false,
      "normaliser": {"in_shift": [...], "in_scale": [...], "out_shift": 0.0, "out_scale": 1.0},
      "tensors": {"w0": [80, 9, 32], ...},            # every tensor name and shape
      "weights_file": "model.safetensors",
      "weights_sha256": "...",                        # sha256 of the weights file's bytes
      "dataset_sha256": "...", "package_version": "0.1.0",
      "training": {...}                               # the TrainConfig used, wall time, final loss
    }

:func:`load_model` checks, in order: both files exist, the JSON parses and has this schema
and a known kind, the weights file's sha256 equals ``weights_sha256`` (a changed byte is an
error), the tensors' names and shapes equal those the metadata implies, the normaliser in the
JSON equals the one in the weights, and ``expect_obs`` / ``expect_kind`` if given. Each failure
is a :class:`ModelError` naming what differs. Loading never writes.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from cvmpc_ros import __version__
from cvmpc_ros.errors import CvmpcError
from cvmpc_ros.learning.ensemble import ACTIVATIONS, ValueEnsemble
from cvmpc_ros.learning.observations import OBS_SETS, obs_dim

SCHEMA = "cvmpc_ros.model/1"
KINDS = ("value_ensemble", "cost_ensemble")
WEIGHTS_FILE = "model.safetensors"
META_FILE = "model.json"
_NORM = ("in_shift", "in_scale", "out_shift", "out_scale")


class ModelError(CvmpcError):
    """A saved model is missing, tampered with, inconsistent, or not what the caller expected."""


@dataclass(frozen=True)
class LoadedModel:
    """A verified model and its metadata."""

    model: ValueEnsemble
    kind: str
    obs_set: str
    gamma: float
    meta: dict[str, Any]  #: the whole model.json
    path: Path  #: the model directory


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def model_dir(path: str | os.PathLike[str]) -> Path:
    """The model directory for either the directory itself or its ``model.json`` / weights path."""
    p = Path(path)
    if p.name in (META_FILE, WEIGHTS_FILE) or p.suffix in (".json", ".safetensors"):
        return p.parent
    return p


def save_model(
    path: str | os.PathLike[str],
    model: ValueEnsemble,
    *,
    kind: str,
    gamma: float,
    dataset_sha256: str | None = None,
    training: dict[str, Any] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write ``model`` to the directory ``path``; returns the path of ``model.json``.

    Raises:
        ModelError: unknown kind, the model has no obs_set, or a model exists there and not ``overwrite``.
    """
    if kind not in KINDS:
        raise ModelError(f"unknown model kind '{kind}'; known: {', '.join(KINDS)}")
    if model.obs_set is None:
        raise ModelError("the model has no obs_set: construct it with ValueEnsemble(..., obs_set=...)")
    d = model_dir(path)
    meta_path, w_path = d / META_FILE, d / WEIGHTS_FILE
    if not overwrite and (meta_path.exists() or w_path.exists()):
        raise ModelError(f"a model already exists in {d} (use --force / overwrite=True to replace it)")
    tensors = {k: v.detach().to("cpu", torch.float32).contiguous() for k, v in model.state_dict().items()}
    blob = st_save(tensors, metadata={"schema": SCHEMA, "kind": kind})
    meta: dict[str, Any] = {
        "schema": SCHEMA,
        "kind": kind,
        "obs_set": model.obs_set,
        "obs_dim": model.D,
        "K": model.K,
        "gamma": float(gamma),
        "hidden": list(model.hidden),
        "activation": model.activation,
        "layer_norm": model.layer_norm,
        "init_seed": model.seed,
        "normaliser": {
            "in_shift": [float(v) for v in tensors["in_shift"]],
            "in_scale": [float(v) for v in tensors["in_scale"]],
            "out_shift": float(tensors["out_shift"]),
            "out_scale": float(tensors["out_scale"]),
        },
        "tensors": {k: list(v.shape) for k, v in tensors.items()},
        "weights_file": WEIGHTS_FILE,
        "weights_sha256": _sha256(blob),
        "dataset_sha256": dataset_sha256,
        "package_version": __version__,
        "training": training or {},
    }
    try:
        d.mkdir(parents=True, exist_ok=True)
        tmp_w, tmp_m = w_path.with_name(w_path.name + ".tmp"), meta_path.with_name(meta_path.name + ".tmp")
        tmp_w.write_bytes(blob)
        tmp_m.write_text(json.dumps(meta, indent=2) + "\n")
        os.replace(tmp_w, w_path)
        os.replace(tmp_m, meta_path)
    except OSError as exc:
        raise ModelError(f"cannot write model to {d}: {exc}") from exc
    return meta_path


def _expected_shapes(meta: dict[str, Any]) -> dict[str, list[int]]:
    K, D, hidden = int(meta["K"]), int(meta["obs_dim"]), [int(h) for h in meta["hidden"]]
    sizes = [D, *hidden, 1]
    shapes: dict[str, list[int]] = {}
    for li in range(len(sizes) - 1):
        shapes[f"w{li}"] = [K, sizes[li], sizes[li + 1]]
        shapes[f"b{li}"] = [K, 1, sizes[li + 1]]
    if meta["layer_norm"]:
        for li, h in enumerate(hidden):
            shapes[f"ln{li}_g"] = [K, 1, h]
            shapes[f"ln{li}_b"] = [K, 1, h]
    shapes.update({"in_shift": [D], "in_scale": [D], "out_shift": [], "out_scale": []})
    return shapes


def _check_meta(meta: Any, where: Path) -> dict[str, Any]:
    if not isinstance(meta, dict):
        raise ModelError(f"{where}: expected a JSON object")
    if meta.get("schema") != SCHEMA:
        raise ModelError(f"{where}: not a cvmpc model (schema {meta.get('schema')!r}, expected {SCHEMA!r})")
    if meta.get("kind") not in KINDS:
        raise ModelError(f"{where}: unknown model kind {meta.get('kind')!r}; known: {', '.join(KINDS)}")
    required = ("obs_set", "obs_dim", "K", "gamma", "hidden", "activation", "layer_norm", "normaliser",
                "tensors", "weights_sha256")
    lacking = [k for k in required if k not in meta]
    if lacking:
        raise ModelError(f"{where}: metadata lacks {', '.join(lacking)}")
    if meta["obs_set"] not in OBS_SETS:
        raise ModelError(f"{where}: unknown obs_set {meta['obs_set']!r}; known: {', '.join(OBS_SETS)}")
    if meta["activation"] not in ACTIVATIONS:
        raise ModelError(f"{where}: unknown activation {meta['activation']!r}")
    try:
        ok = (int(meta["obs_dim"]) == obs_dim(meta["obs_set"]) and int(meta["K"]) >= 1
              and len(meta["hidden"]) >= 1 and all(int(h) >= 1 for h in meta["hidden"])
              and 0.0 <= float(meta["gamma"]) < 1.0)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ModelError(f"{where}: inconsistent metadata (obs_set {meta['obs_set']!r} has "
                         f"{obs_dim(meta['obs_set'])} features, obs_dim {meta.get('obs_dim')!r}, "
                         f"K {meta.get('K')!r}, hidden {meta.get('hidden')!r}, gamma {meta.get('gamma')!r})")
    return meta


def read_model_meta(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The verified-schema ``model.json`` of a model directory (weights not checked)."""
    d = model_dir(path)
    meta_path = d / META_FILE
    if not meta_path.is_file():
        raise ModelError(f"no model metadata: {meta_path} does not exist")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"{meta_path}: not valid JSON: {exc}") from exc
    return _check_meta(meta, meta_path)


def load_model(
    path: str | os.PathLike[str],
    expect_obs: str | None = None,
    expect_kind: str | None = None,
    device: str | torch.device = "cpu",
) -> LoadedModel:
    """Load and verify a model directory (or its ``model.json`` path); see the module docstring.

    Raises:
        ModelError: naming the file and what is wrong or differs.
    """
    d = model_dir(path)
    meta = read_model_meta(d)
    meta_path = d / META_FILE
    w_path = d / str(meta.get("weights_file", WEIGHTS_FILE))
    if not w_path.is_file():
        raise ModelError(f"model weights {w_path} do not exist")
    if expect_kind is not None and meta["kind"] != expect_kind:
        raise ModelError(f"{meta_path}: model kind is '{meta['kind']}', expected '{expect_kind}'")
    if expect_obs is not None and meta["obs_set"] != expect_obs:
        raise ModelError(f"{meta_path}: model observes '{meta['obs_set']}', expected '{expect_obs}'")
    blob = w_path.read_bytes()
    digest = _sha256(blob)
    if digest != meta["weights_sha256"]:
        raise ModelError(f"{w_path}: sha256 {digest[:12]}... does not match model.json's "
                         f"{str(meta['weights_sha256'])[:12]}... (weights changed after saving?)")
    try:
        tensors = st_load(blob)
    except (SafetensorError, ValueError, RuntimeError) as exc:
        raise ModelError(f"{w_path}: not a readable safetensors file: {exc}") from exc
    want = _expected_shapes(meta)
    got = {k: list(v.shape) for k, v in tensors.items()}
    if meta["tensors"] != want:
        raise ModelError(f"{meta_path}: 'tensors' {meta['tensors']} disagree with the architecture {want}")
    if got != want:
        missing = sorted(set(want) - set(got))
        extra = sorted(set(got) - set(want))
        wrong = sorted(k for k in set(want) & set(got) if want[k] != got[k])
        raise ModelError(f"{w_path}: tensors do not match model.json (missing {missing}, unexpected {extra}, "
                         f"wrong shape {[f'{k}: {got[k]} != {want[k]}' for k in wrong]})")
    norm = meta["normaliser"]
    for k in _NORM:
        a = np.asarray(norm.get(k, np.nan), dtype=np.float64)
        b = tensors[k].double().numpy()
        if a.shape != b.shape or not np.allclose(a, b, rtol=1e-6, atol=1e-7):
            raise ModelError(f"{meta_path}: normaliser '{k}' differs from the one stored in the weights")
    model = ValueEnsemble(int(meta["obs_dim"]), int(meta["K"]), [int(h) for h in meta["hidden"]],
                          meta["activation"], bool(meta["layer_norm"]), int(meta.get("init_seed", 0)),
                          obs_set=meta["obs_set"])
    model.load_state_dict(tensors, strict=True)
    model.to(device).eval().requires_grad_(False)
    return LoadedModel(model, meta["kind"], meta["obs_set"], float(meta["gamma"]), meta, d)
