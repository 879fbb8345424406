"""Offline learning core: observations, labelled transitions, the batched ensemble, Bellman and
one-step cost training, and 'cvmpc train' (ROS-free, CPU, one torch thread)."""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from cvmpc_ros.errors import ConfigError, InputError, NotFoundError
from cvmpc_ros.learning.dataset import (
    DatasetError,
    TransitionDataset,
    concatenate,
    synthetic_chain,
    transitions_from_episode,
)
from cvmpc_ros.learning.ensemble import ValueEnsemble, ensemble_gflops
from cvmpc_ros.learning.observations import (
    OBS_INDEX,
    obs_dim,
    observe,
    split_state,
    state_from_tray,
)
from cvmpc_ros.learning.training import TrainConfig, load_train_config, train_value_ensemble

GAMMA = 0.99
CHAIN_LEN = 50  #: states per synthetic episode (49 transitions)


# -- observations ---------------------------------------------------------------------------------
def test_observation_sets_layout() -> None:
    assert {k: obs_dim(k) for k in OBS_INDEX} == {"full": 18, "vel_acc_rot": 15, "vel_acc": 6, "rot": 9}
    x = torch.arange(24.0).reshape(1, 24)
    # full = [p, v, a, R]
    assert observe(x, "full")[0].tolist() == [0, 1, 2, 12, 13, 14, 18, 19, 20, *range(3, 12)]
    assert observe(x, "vel_acc")[0].tolist() == [12, 13, 14, 18, 19, 20]
    assert observe(x, "rot")[0].tolist() == list(range(3, 12))
    assert observe(x, "vel_acc_rot")[0].tolist() == [12, 13, 14, 18, 19, 20, *range(3, 12)]
    xn = np.random.default_rng(0).normal(size=(5, 7, 24))
    for k in OBS_INDEX:  # numpy and torch agree, any leading shape
        np.testing.assert_array_equal(observe(xn, k), observe(torch.as_tensor(xn), k).numpy())
    with pytest.raises(NotFoundError, match="observation set 'bogus'"):
        observe(x, "bogus")
    with pytest.raises(InputError, match="24"):
        observe(torch.zeros(3, 23), "rot")


def test_state_from_tray_kinematics(panda) -> None:  # type: ignore[no-untyped-def]
    """The 24-vector is built from what TrayKinematics returns, R row-major, and splits back."""
    from cvmpc_ros.robot.kinematics import TrayKinematics

    kin = TrayKinematics(panda, dtype=torch.float64)
    rng = np.random.default_rng(1)
    q = torch.as_tensor(rng.uniform(panda.q_lower, panda.q_upper, (4, 7)))
    ts = kin(q, torch.as_tensor(rng.normal(size=(4, 7))), torch.as_tensor(rng.normal(size=(4, 7))))
    x = state_from_tray(ts.p, ts.R, ts.v, ts.w, ts.a, ts.alpha)
    assert x.shape == (4, 24)
    assert torch.equal(x[:, 3:6], ts.R[:, 0, :])  # first row of R
    for got, want in zip(split_state(x), (ts.p, ts.R, ts.v, ts.w, ts.a, ts.alpha), strict=True):
        assert torch.equal(got, want)
    assert torch.equal(observe(x, "rot").reshape(4, 3, 3), ts.R)


# -- transitions and dataset files -------------------------------------------------------------------
def _states(n: int) -> np.ndarray:
    s = np.zeros((n, 24))
    s[:, 0] = np.arange(n)
    s[:, 3:12] = np.eye(3).reshape(9)
    return s


def test_transitions_from_episode_labels() -> None:
    s = _states(6)
    ok = transitions_from_episode(s, None, c_friction=2.0)
    assert ok.x.shape == (5, 24) and ok.x.dtype == np.float32
    np.testing.assert_array_equal(ok.x_next[:, 0], ok.x[:, 0] + 1)
    assert ok.c.tolist() == [0] * 5 and ok.done.tolist() == [False] * 4 + [True] and not ok.slipped
    # slip at transition k=2 (x_3 is the first slipped state): labelled, and the rest dropped
    sl = transitions_from_episode(s, 2, c_friction=2.0)
    assert sl.x[:, 0].tolist() == [0, 1, 2] and sl.x_next[-1, 0] == 3
    assert sl.c.tolist() == [0, 0, 2.0] and sl.done.tolist() == [False, False, True] and sl.slipped
    for bad in (-1, 5):
        with pytest.raises(DatasetError, match="slip_index"):
            transitions_from_episode(s, bad)
    with pytest.raises(DatasetError, match="at least 2"):
        transitions_from_episode(s[:1], None)
    s[2, 5] = np.nan
    with pytest.raises(DatasetError, match="NaN"):
        transitions_from_episode(s, None)


def test_dataset_roundtrip_and_errors(tmp_path: Path) -> None:
    ds = concatenate([transitions_from_episode(_states(5), None), transitions_from_episode(_states(7), 3, 1.5)],
                     source="unit", c_friction=1.5, control_dt=0.02, extra_metadata={"bags": ["a", "b"]})
    assert len(ds) == 4 + 4 and ds.n_episodes == 2 and ds.n_slips == 1
    assert ds.episode.tolist() == [0] * 4 + [1] * 4
    assert ds.metadata["n_slips"] == 1 and ds.metadata["bags"] == ["a", "b"]
    p = ds.save(tmp_path / "d")  # .npz appended
    assert p.name == "d.npz"
    back = TransitionDataset.load(p)
    for k in ("x", "c", "x_next", "done", "episode"):
        np.testing.assert_array_equal(getattr(back, k), getattr(ds, k))
        assert getattr(back, k).dtype == getattr(ds, k).dtype
    assert back.metadata == ds.metadata and back.sha256() == ds.sha256()
    # the file opens with allow_pickle=False and holds the metadata as JSON
    with np.load(p, allow_pickle=False) as z:
        assert json.loads(str(z["metadata"]))["schema"] == "cvmpc_ros.transitions/1"
    changed = TransitionDataset(ds.x, ds.c * 2, ds.x_next, ds.done, ds.episode, ds.metadata)
    assert changed.sha256() != ds.sha256()

    with pytest.raises(DatasetError, match="does not exist"):
        TransitionDataset.load(tmp_path / "missing.npz")
    bad = tmp_path / "corrupt.npz"
    bad.write_bytes(p.read_bytes()[:100])
    with pytest.raises(DatasetError, match="not a readable"):
        TransitionDataset.load(bad)
    other = tmp_path / "other.npz"
    np.savez(other, y=np.zeros(3))
    with pytest.raises(DatasetError, match="missing x"):
        TransitionDataset.load(other)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, **{k: getattr(ds, k) for k in ("x", "c", "x_next", "done", "episode")},
             metadata=np.array([{"a": 1}], dtype=object))
    with pytest.raises(DatasetError):
        TransitionDataset.load(pickled)
    empty = concatenate([], source="none", c_friction=1.0, control_dt=0.02)
    with pytest.raises(DatasetError, match="empty"):
        empty.save(tmp_path / "empty.npz")
    empty.save(tmp_path / "empty.npz", allow_empty=True)
    with pytest.raises(DatasetError, match="no transitions"):
        TransitionDataset.load(tmp_path / "empty.npz")
    with pytest.raises(DatasetError, match=r"must be"):
        TransitionDataset(ds.x[:3], ds.c, ds.x_next, ds.done, ds.episode, {})


# -- the batched ensemble ------------------------------------------------------------------------------
@pytest.mark.parametrize("layer_norm", [False, True])
def test_ensemble_paths_agree(layer_norm: bool) -> None:
    m = ValueEnsemble(9, 6, (16, 8), activation="silu", layer_norm=layer_norm, seed=3, obs_set="rot")
    m.fit_normaliser(np.random.default_rng(0).normal(0.2, 0.5, (50, 9)), out_scale=2.0, out_shift=0.5)
    x = torch.randn(1100, 9)
    ref = m(x)
    assert ref.shape == (6, 1100)
    for chunk in (0, 100, 512):  # the fast path (folded normalisers, chunks) equals forward()
        torch.testing.assert_close(m.evaluate(x, chunk=chunk), ref, atol=1e-5, rtol=1e-5)
    assert m.evaluate(x.reshape(11, 100, 9)).shape == (6, 11, 100)
    torch.testing.assert_close(m.forward_members(x, torch.tensor([4, 1])), ref[[4, 1]])
    per_member = x[:50].unsqueeze(0).expand(6, -1, -1)  # (K, B, D) input, one batch per member
    torch.testing.assert_close(m(per_member), ref[:, :50])
    s24 = torch.randn(7, 24)
    torch.testing.assert_close(m.evaluate_states(s24), m(observe(s24, "rot")), atol=1e-5, rtol=1e-5)
    with pytest.raises(InputError):
        m.forward_members(x, torch.tensor([6]))


def test_ensemble_members_independently_initialised() -> None:
    a = ValueEnsemble(6, 5, (8, 8), seed=0)
    b = ValueEnsemble(6, 3, (8, 8), seed=0)
    c = ValueEnsemble(6, 5, (8, 8), seed=1)
    w = a.w0.detach()
    assert all(not torch.equal(w[i], w[j]) for i in range(5) for j in range(i))
    assert torch.equal(a.w1[:3], b.w1) and torch.equal(a.b0[:3], b.b0)  # member i's init ignores K
    assert not torch.equal(a.w0, c.w0)


def _per_member_reference(m: ValueEnsemble, obs: torch.Tensor) -> tuple[torch.Tensor, int]:
    """Values (K, B) of ``m`` the plain way — one member at a time, normaliser applied to the input,
    float64, no packing, no tiles — and the multiply-adds it did per state."""
    sizes = (m.D, *m.hidden, 1)
    out, madds = [], 0
    with torch.no_grad():
        u0 = (obs.double() - m.in_shift.double()) / m.in_scale.double()
        for k in range(m.K):
            u = u0
            for li in range(len(sizes) - 1):
                w, b = getattr(m, f"w{li}")[k].double(), getattr(m, f"b{li}")[k, 0].double()
                u = u @ w + b
                madds += w.shape[0] * w.shape[1]
                if li < len(sizes) - 2:
                    if m.layer_norm:
                        u = F.layer_norm(u, (u.shape[-1],)) * getattr(m, f"ln{li}_g")[k, 0].double() \
                            + getattr(m, f"ln{li}_b")[k, 0].double()
                    u = {"relu": torch.relu, "silu": F.silu, "tanh": torch.tanh}[m.activation](u)
            out.append(u[:, 0] * m.out_scale.double() + m.out_shift.double())
    return torch.stack(out), madds


@pytest.mark.parametrize(("activation", "layer_norm"), [("relu", False), ("relu", True), ("silu", False),
                                                        ("tanh", True)])
def test_fast_path_equals_a_per_member_reference(activation: str, layer_norm: bool) -> None:
    """evaluate / evaluate_columns (packed weights, folded biases, tiles, worker threads, a member
    prefix) against one-member-at-a-time float64 forwards on random inputs, every tiling."""
    m = ValueEnsemble(9, 7, (16, 8, 5), activation=activation, layer_norm=layer_norm, seed=3)
    m.fit_normaliser(np.random.default_rng(0).normal(0.2, 0.5, (50, 9)), out_scale=3.0, out_shift=0.5)
    with torch.no_grad():  # LayerNorm affine away from (1, 0) so that a dropped gain would show
        for name, p in m.named_parameters():
            if name.startswith("ln"):
                p.add_(0.3 * torch.randn_like(p))
    x = torch.randn(1100, 9) * m.in_scale + m.in_shift
    ref, _ = _per_member_reference(m, x)
    scale = float(ref.abs().max())
    for chunk in (0, 1, 37, 512, 5000):
        for workers in (1, 2, 3):
            for members in (0, 4):
                v = m.evaluate(x, chunk=chunk, workers=workers, members=members)
                want = ref if members == 0 else ref[:members]
                assert v.shape == want.shape and v.dtype == torch.float32
                err = float((v.double() - want).abs().max())
                assert err <= 2e-6 * scale, (chunk, workers, members, err, scale)
    cols = m.input_columns(1100)
    cols[:9] = x.T
    torch.testing.assert_close(m.evaluate_columns(cols), m.evaluate(x), rtol=0, atol=0)
    assert m.evaluate(torch.empty(0, 9)).shape == (7, 0)
    with pytest.raises(InputError):
        m.evaluate_columns(x.T.contiguous())  # no ones row
    md = ValueEnsemble(9, 7, (16, 8, 5), activation=activation, layer_norm=layer_norm, seed=3).double()
    md.load_state_dict(m.state_dict())
    v64 = md.evaluate(x.double(), chunk=100, workers=2)
    assert v64.dtype == torch.float64 and float((v64 - ref).abs().max()) <= 1e-10 * scale


def test_worker_threads_run_torch_single_threaded() -> None:
    """Each thread of the ensemble's worker pool runs torch on one thread (else n workers would
    start n OpenMP teams on the machine's cores), and creating the pool leaves the caller's count."""
    import threading

    from cvmpc_ros.learning import ensemble as ens

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        old = ens._POOLS.pop((os.getpid(), 4), None)
        if old is not None:
            old.shutdown()
        pool = ens._pool(4)
        assert torch.get_num_threads() == 2
        ready = threading.Barrier(4)

        def count() -> tuple[str, int]:
            ready.wait(timeout=30)  # four tasks at once: one on each thread
            return threading.current_thread().name, torch.get_num_threads()

        got = [f.result(timeout=60) for f in [pool.submit(count) for _ in range(4)]]
        assert len({name for name, _ in got}) == 4 and all(n == 1 for _, n in got), got
    finally:
        torch.set_num_threads(before)


def _values_in_child(seed: int) -> list[float]:
    m = ValueEnsemble(6, 4, (8, 8), seed=seed)
    return m.evaluate(torch.ones(50, 6), workers=2)[:, 0].tolist()


def test_worker_threads_survive_a_fork() -> None:
    """A process forked after the ensemble's worker pool exists (the parallel eval / demo
    collection) gets its own pool: the parent's threads are not in the child, whose pass would
    otherwise wait for them forever."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    m = ValueEnsemble(6, 4, (8, 8), seed=5)
    want = m.evaluate(torch.ones(50, 6), workers=2)[:, 0].tolist()  # the parent's pool now exists
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork")) as pool:
        got = pool.submit(_values_in_child, 5).result(timeout=120)
    assert got == pytest.approx(want, rel=1e-6, abs=1e-6)


def test_packed_weights_follow_the_parameters() -> None:
    """The packed inference weights are cached, and rebuilt when a parameter or the normaliser
    changes in place (an optimizer step, load_state_dict) or the dtype changes."""
    m = ValueEnsemble(6, 3, (8,), seed=0)
    x = torch.randn(20, 6)
    v0 = m.evaluate(x)
    assert m.packed() is m.packed()
    with torch.no_grad():
        m.w1.mul_(2.0)  # in place, like an optimizer step: the output layer doubles
        m.b1.mul_(2.0)
    torch.testing.assert_close(m.evaluate(x), 2.0 * v0)
    m.fit_normaliser(np.ones((4, 6)), out_scale=5.0)
    torch.testing.assert_close(m.evaluate(x), _per_member_reference(m, x)[0].float(), rtol=1e-5, atol=1e-5)
    assert m.double().evaluate(x.double()).dtype == torch.float64


def test_ensemble_flop_count_is_explicit() -> None:
    """The bench's FLOP count: 2 per multiply-add of every layer of every used member, checked
    against a hand count for a tiny ensemble and against the multiply-adds a per-member forward
    does; ensemble_timing's GFLOP/s is that count over its own median time."""
    from cvmpc_ros.learning.ensemble import ensemble_timing

    m = ValueEnsemble(3, 2, (4, 5))
    assert m.flops_per_state() == 2 * 2 * (3 * 4 + 4 * 5 + 5 * 1) == 148
    assert m.flops_per_state(members=1) == 74 and m.flops_per_state(members=9) == 148
    for D, K, hidden in ((15, 80, (32, 32)), (6, 5, (8, 16, 4))):
        m = ValueEnsemble(D, K, hidden)
        _, madds = _per_member_reference(m, torch.randn(1, D))
        assert m.flops_per_state() == 2 * madds
    assert ValueEnsemble(15, 80, (32, 32)).flops_per_state() == 245_760  # the shipped model's shape
    t = ensemble_timing(m, 300, chunk=64, repeats=3, warmup=1)
    assert t["gflops"] == pytest.approx(m.flops_per_state() * 300 / (t["ms"] * 1e-3) / 1e9)
    assert math.isfinite(ensemble_gflops(m, 300, repeats=2))


# -- training ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def chain() -> TransitionDataset:
    """10 straight-line episodes of 50 states; 5 slip on their last transition (c = 1)."""
    return synthetic_chain(n_episodes=10, length=CHAIN_LEN, slip_fraction=0.5, c_friction=1.0, seed=0)


@pytest.fixture(scope="module")
def chain_model(chain: TransitionDataset):  # type: ignore[no-untyped-def]
    torch.set_num_threads(1)
    return train_value_ensemble(chain, obs_set="full", K=8, gamma=GAMMA, epochs=200, batch_size=64, lr=1e-3,
                                hidden=(32, 32), seed=0)


def _analytic_value(ds: TransitionDataset, gamma: float) -> np.ndarray:
    v = np.zeros(len(ds))
    for e in np.unique(ds.episode):
        idx = np.flatnonzero(ds.episode == e)
        if ds.c[idx].max() > 0:  # slip on the last transition k: V(x_t) = gamma^(k - t) c
            v[idx] = gamma ** (len(idx) - 1 - np.arange(len(idx))) * ds.c[idx].max()
    return v


def test_bellman_training_matches_analytic_values(chain: TransitionDataset, chain_model) -> None:  # type: ignore[no-untyped-def]
    """TD(0) on Eq. 1 recovers V(x_t) = gamma^(k-t) c along slip episodes and 0 along the others:
    the ensemble mean within 0.05 (c = 1) everywhere, each member within 0.2, and the start of a slip
    episode (V = 0.99^48 = 0.62) is told apart from a safe one."""
    model = chain_model.model
    v = model.evaluate_states(torch.as_tensor(chain.x)).numpy()  # (K, T)
    want = _analytic_value(chain, GAMMA)
    err_mean = np.abs(v.mean(0) - want)
    assert err_mean.max() < 0.05, f"ensemble-mean error {err_mean.max():.3f}"
    assert np.abs(v - want).max() < 0.2
    assert np.abs(v - want).mean() < 0.02
    starts = np.flatnonzero(np.r_[True, np.diff(chain.episode) != 0])
    slip_start = starts[want[starts] > 0]
    assert np.allclose(v.mean(0)[slip_start], GAMMA ** (CHAIN_LEN - 2), atol=0.05)
    hist = chain_model.history
    assert hist.shape == (200, 8) and hist[-1].mean() < 0.05 * hist[0].mean()


def test_ensemble_disagrees_off_the_data(chain: TransitionDataset, chain_model) -> None:  # type: ignore[no-untyped-def]
    """Member std across K on states 1 m away from the data (velocity reversed) vs on the data."""
    model = chain_model.model
    x = torch.as_tensor(chain.x)
    std_on = float(model.evaluate_states(x).std(0).mean())
    far = x.clone()
    g = torch.Generator().manual_seed(0)
    far[:, 0:3] += torch.nn.functional.normalize(torch.randn(len(x), 3, generator=g), dim=1)
    far[:, 12:15] *= -1
    std_off = float(model.evaluate_states(far).std(0).mean())
    assert std_off > 10 * std_on, f"off-data std {std_off:.4f} vs on-data {std_on:.4f}"


def test_one_step_cost_target_learns_c() -> None:
    """target='cost' regresses c: the slip transitions (the ones with an acceleration spike) -> 1, others -> 0."""
    rng = np.random.default_rng(0)
    eps = []
    for e in range(10):
        s = np.zeros((CHAIN_LEN, 24))
        s[:, 3:12] = np.eye(3).reshape(9)
        d = np.r_[rng.normal(size=2), 0.0]
        d /= np.linalg.norm(d)
        s[:, 0:3] = np.linspace(0.1, 0.6, CHAIN_LEN)[:, None] * d
        s[:, 12:15] = 0.5 * d
        slip = e % 2 == 0
        if slip:
            s[CHAIN_LEN - 2, 18:21] = 3.0 * d  # the acceleration that made it slip
        eps.append(transitions_from_episode(s, CHAIN_LEN - 2 if slip else None, c_friction=1.0))
    ds = concatenate(eps, source="unit", c_friction=1.0, control_dt=0.02)
    res = train_value_ensemble(ds, obs_set="full", K=8, epochs=200, batch_size=64, lr=1e-3, seed=0, target="cost")
    assert res.config.kind == "cost_ensemble"
    c_hat = res.model.evaluate_states(torch.as_tensor(ds.x)).numpy().mean(0)
    np.testing.assert_allclose(c_hat[ds.c > 0], 1.0, atol=0.15)
    assert np.abs(c_hat[ds.c == 0]).max() < 0.05


def test_training_deterministic_and_polyak(chain: TransitionDataset) -> None:
    kw = {"obs_set": "vel_acc", "K": 3, "epochs": 2, "batch_size": 32, "hidden": (8,), "seed": 5}
    a, b = train_value_ensemble(chain, **kw), train_value_ensemble(chain, **kw)
    np.testing.assert_array_equal(a.history, b.history)
    assert all(torch.equal(p, q) for p, q in zip(a.model.state_dict().values(), b.model.state_dict().values(),
                                                   strict=True))
    c = train_value_ensemble(chain, **{**kw, "seed": 6})
    assert not np.array_equal(a.history, c.history)
    reports = []
    p = train_value_ensemble(chain, **kw, target_tau=0.005, progress=reports.append)
    assert [r.epoch for r in reports] == [1, 2] and np.isfinite(p.history).all()
    with pytest.raises(ConfigError, match="unknown training settings"):
        train_value_ensemble(chain, bogus=1)
    with pytest.raises(DatasetError, match="no transitions"):
        train_value_ensemble(concatenate([], source="x", c_friction=1.0, control_dt=0.02))


def test_train_config_file(tmp_path: Path) -> None:
    assert load_train_config() == TrainConfig()  # config/learning.yaml holds the dataclass defaults
    p = tmp_path / "l.yaml"
    p.write_text("train:\n  hidden: [64, 16]\n  obs_set: full\n")
    cfg = load_train_config(p)
    assert cfg.hidden == (64, 16) and cfg.obs_set == "full" and cfg.ensemble_size == 80
    p.write_text("train:\n  hiden: [64]\n")
    with pytest.raises(ConfigError, match=r"train\.hiden"):
        load_train_config(p)
    p.write_text("train:\n  gamma: 1.5\n")
    with pytest.raises(ConfigError, match="gamma"):
        load_train_config(p)


# -- cvmpc train --------------------------------------------------------------------------------------
def _train_cli(argv: list[str]) -> int:
    from cvmpc_ros.cli import train

    parser = argparse.ArgumentParser()
    train.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["train", *argv])
    return int(args.func(args))


def test_cvmpc_train(tmp_path: Path, chain: TransitionDataset, capsys: pytest.CaptureFixture[str]) -> None:
    from cvmpc_ros.learning.model_io import load_model

    data = chain.save(tmp_path / "chain.npz")
    out = tmp_path / "model"
    argv = [str(data), "-o", str(out), "--obs", "full", "--ensemble", "4", "--epochs", "3", "--hidden", "16", "16",
            "--seed", "1"]
    assert _train_cli(argv) == 0
    text = capsys.readouterr().out
    assert "epoch    3/3" in text and "wrote" in text
    assert (out / "model.safetensors").is_file() and (out / "model.json").is_file()
    assert (out / "training.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    lm = load_model(out, expect_obs="full", expect_kind="value_ensemble")
    assert lm.model.K == 4 and lm.model.hidden == (16, 16) and lm.meta["dataset_sha256"] == chain.sha256()
    assert lm.meta["training"]["epochs"] == 3 and lm.meta["training"]["n_slips"] == 5
    before = (out / "model.safetensors").read_bytes()
    with pytest.raises(InputError, match="--force"):
        _train_cli(argv)
    assert (out / "model.safetensors").read_bytes() == before
    assert _train_cli([*argv, "--force", "--target", "cost", "--quiet"]) == 0
    assert load_model(out).kind == "cost_ensemble"

    empty = concatenate([], source="none", c_friction=1.0, control_dt=0.02).save(tmp_path / "e.npz", allow_empty=True)
    with pytest.raises(DatasetError, match="no transitions"):
        _train_cli([str(empty), "-o", str(tmp_path / "m2")])
    assert not (tmp_path / "m2" / "model.json").exists()


def test_ensemble_and_training_on_device(chain: TransitionDataset, device: str) -> None:
    """Every torch device present: the fast path equals forward(), and a short training runs there."""
    res = train_value_ensemble(chain, obs_set="rot", K=3, epochs=1, batch_size=64, hidden=(8,), device=device)
    m = res.model
    assert m.device.type == torch.device(device).type
    x = torch.as_tensor(chain.x, device=device) + 0.01 * torch.randn(len(chain), 24, device=device)
    torch.testing.assert_close(m.evaluate_states(x, chunk=256), m(observe(x, "rot")), atol=1e-4, rtol=1e-4)
