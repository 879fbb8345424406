"""Model files: model.safetensors + model.json, verified on load (hash, shapes, kind, obs set)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from cvmpc_ros.learning.ensemble import ValueEnsemble
from cvmpc_ros.learning.model_io import ModelError, load_model, save_model


def _model(layer_norm: bool = False) -> ValueEnsemble:
    m = ValueEnsemble(15, 5, (12, 7), activation="silu", layer_norm=layer_norm, seed=2, obs_set="vel_acc_rot")
    m.fit_normaliser(np.random.default_rng(0).normal(0.1, 0.3, (40, 15)), out_scale=1.5)
    with torch.no_grad():  # move away from the initialisation so the round trip is not trivial
        for p in m.parameters():
            p.add_(0.01 * torch.randn_like(p))
    return m


def _snapshot(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


@pytest.mark.parametrize("layer_norm", [False, True])
def test_roundtrip_identical_outputs(tmp_path: Path, layer_norm: bool) -> None:
    m = _model(layer_norm)
    meta_path = save_model(tmp_path / "m", m, kind="value_ensemble", gamma=0.99, dataset_sha256="ab" * 32,
                           training={"epochs": 3})
    assert meta_path == tmp_path / "m" / "model.json"
    x = torch.randn(300, 24)
    for path in (tmp_path / "m", meta_path):  # the directory or its model.json
        lm = load_model(path, expect_obs="vel_acc_rot", expect_kind="value_ensemble")
        assert lm.kind == "value_ensemble" and lm.obs_set == "vel_acc_rot" and lm.gamma == 0.99
        assert torch.equal(lm.model.evaluate_states(x), m.evaluate_states(x))
        assert torch.equal(lm.model(x[:, :15]), m(x[:, :15]))
    meta = json.loads(meta_path.read_text())
    assert meta["K"] == 5 and meta["hidden"] == [12, 7] and meta["dataset_sha256"] == "ab" * 32
    assert meta["package_version"] and meta["training"] == {"epochs": 3}
    assert meta["normaliser"]["out_scale"] == 1.5 and len(meta["normaliser"]["in_scale"]) == 15
    # safetensors only: the weights file is a JSON header + raw tensors, no pickle opcodes
    blob = (tmp_path / "m" / "model.safetensors").read_bytes()
    assert blob[8:9] == b"{" and b"\x80\x04" not in blob[:64]


def test_load_errors_name_what_differs(tmp_path: Path) -> None:
    d = tmp_path / "m"
    save_model(d, _model(), kind="cost_ensemble", gamma=0.9)
    snap = _snapshot(d)
    with pytest.raises(ModelError, match="observes 'vel_acc_rot', expected 'rot'"):
        load_model(d, expect_obs="rot")
    with pytest.raises(ModelError, match="kind is 'cost_ensemble', expected 'value_ensemble'"):
        load_model(d, expect_kind="value_ensemble")
    with pytest.raises(ModelError, match="already exists"):
        save_model(d, _model(), kind="value_ensemble", gamma=0.9)
    assert _snapshot(d) == snap  # nothing was overwritten

    # tampered weights: one byte changed
    w = d / "model.safetensors"
    blob = bytearray(w.read_bytes())
    blob[-3] ^= 0x01
    w.write_bytes(bytes(blob))
    with pytest.raises(ModelError, match="sha256"):
        load_model(d)
    assert w.read_bytes() == bytes(blob)  # loading never writes
    w.write_bytes(snap["model.safetensors"])
    load_model(d)

    meta_p = d / "model.json"
    meta = json.loads(snap["model.json"])
    for change, pattern in (
        ({"kind": "policy"}, "unknown model kind 'policy'"),
        ({"schema": "something/1"}, "not a cvmpc model"),
        ({"hidden": [12, 8]}, "tensors"),  # shapes in the weights no longer match the metadata
        ({"obs_set": "rot", "obs_dim": 9}, "tensors"),
        ({"obs_set": "rot"}, "inconsistent metadata"),
    ):
        meta_p.write_text(json.dumps({**meta, **change}))
        with pytest.raises(ModelError, match=pattern):
            load_model(d)
    # architecture and tensor list edited consistently: the weights file itself disagrees
    tensors = {**meta["tensors"], "w1": [5, 12, 8], "b1": [5, 1, 8], "w2": [5, 8, 1]}
    meta_p.write_text(json.dumps({**meta, "hidden": [12, 8], "tensors": tensors}))
    with pytest.raises(ModelError, match=r"wrong shape \['b1"):
        load_model(d)
    meta_p.write_text(json.dumps({**meta, "normaliser": {**meta["normaliser"], "out_scale": 3.0}}))
    with pytest.raises(ModelError, match="normaliser 'out_scale'"):
        load_model(d)
    meta_p.write_text("{not json")
    with pytest.raises(ModelError, match="not valid JSON"):
        load_model(d)
    meta_p.write_bytes(snap["model.json"])

    w.unlink()
    with pytest.raises(ModelError, match=r"model\.safetensors do not exist"):
        load_model(d)
    with pytest.raises(ModelError, match="does not exist"):
        load_model(tmp_path / "nowhere")


def test_save_rejects_bad_input(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="unknown model kind"):
        save_model(tmp_path / "a", _model(), kind="policy", gamma=0.99)
    with pytest.raises(ModelError, match="obs_set"):
        save_model(tmp_path / "b", ValueEnsemble(4, 2, (3,)), kind="value_ensemble", gamma=0.99)
    save_model(tmp_path / "c", _model(), kind="value_ensemble", gamma=0.99)
    save_model(tmp_path / "c", _model(True), kind="value_ensemble", gamma=0.99, overwrite=True)
    assert load_model(tmp_path / "c").model.layer_norm
