"""CV-MPC's conservative ensemble return (paper Eq. 2) and its configuration errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from cvmpc_ros.control.costs.value_ensemble import ValueEnsembleCost, ValueEnsembleCostConfig
from cvmpc_ros.control.factory import make_controller
from cvmpc_ros.control.rollout import RolloutState
from cvmpc_ros.control.spec import load_controller_spec
from cvmpc_ros.errors import ConfigError, CvmpcError, NotFoundError
from cvmpc_ros.learning.ensemble import ValueEnsemble
from cvmpc_ros.learning.model_io import save_model


@pytest.fixture
def model_dir(tmp_path: Path) -> Path:
    """A small model on the observation set the shipped cvmpc controllers expect."""
    obs = load_controller_spec("cvmpc").value_ensemble.obs  # type: ignore[union-attr]
    from cvmpc_ros.learning.observations import obs_dim

    m = ValueEnsemble(obs_dim(obs), 6, (8, 8), obs_set=obs, seed=3)
    save_model(tmp_path / "m", m, kind="value_ensemble", gamma=0.9)
    return tmp_path / "m"


def _traj(panda, n: int = 5):  # type: ignore[no-untyped-def]
    ctrl = make_controller("mpc-goal", None, panda=panda)
    st = RolloutState(q=torch.tensor(panda.config.home_q("center"), dtype=torch.float32), dq=torch.zeros(7),
                      goal=torch.tensor([0.5, 0.2, 0.5]))
    acts = torch.randn(n, ctrl.rollout.horizon, 7)
    return ctrl.rollout.trajectory(st, acts), ctrl.rollout.horizon


@pytest.mark.parametrize("pess", ["isp", "pwp"])
def test_pessimistic_return_matches_equation_2(panda, pess: str) -> None:  # type: ignore[no-untyped-def]
    traj, H = _traj(panda)
    m = ValueEnsemble(9, 6, (8, 8), obs_set="rot", seed=3)
    lam, gamma = 0.7, 0.9
    cfg = ValueEnsembleCostConfig(lam=lam, pessimism=pess, weight=2.0, members=4)
    cost = ValueEnsembleCost(cfg, m, H, gamma, torch.device("cpu"), torch.float32)
    out = cost(traj)
    assert out.shape == (5, H) and not out[:, 1:].any()
    # by hand: V_i(x_{n,h}) from the rotation (row-major), members 0..3
    obs = traj.tray.R.reshape(5, H, 9)
    V = m(obs.reshape(-1, 9)).reshape(m.K, 5, H)[:4].detach()
    disc = gamma ** torch.arange(H, dtype=torch.float32)
    if pess == "isp":
        G = (V * disc).sum(-1)
        ref = torch.log(torch.exp(G / lam).sum(0))
    else:
        ref = (torch.log(torch.exp(V / lam).sum(0)) * disc).sum(-1)
    assert torch.allclose(out[:, 0], 2.0 * ref, rtol=1e-4, atol=1e-4), f"{out[:, 0]} vs {2 * ref}"


def test_isp_is_less_pessimistic_than_pwp(panda) -> None:  # type: ignore[no-untyped-def]
    """With gamma = 1: sum_i prod_h e^{a_ih} <= prod_h sum_i e^{a_ih} (all terms positive), so
    PWP = sum_h LSE_i(V_ih / lam) >= LSE_i(sum_h V_ih / lam) = ISP — the over-pessimism of PWP."""
    traj, H = _traj(panda)
    m = ValueEnsemble(9, 6, (8, 8), obs_set="rot", seed=3)
    isp = ValueEnsembleCost(ValueEnsembleCostConfig(lam=1.0), m, H, 1.0, torch.device("cpu"), torch.float32)
    pwp = ValueEnsembleCost(ValueEnsembleCostConfig(lam=1.0, pessimism="pwp"), m, H, 1.0, torch.device("cpu"),
                            torch.float32)
    a, b = isp.pessimistic_return(traj), pwp.pessimistic_return(traj)
    assert bool((b >= a - 1e-5).all()), f"PWP {b} < ISP {a}"


def test_configuration_errors(panda, model_dir: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    m = ValueEnsemble(9, 6, (8, 8), obs_set="rot")
    dev = torch.device("cpu")
    with pytest.raises(ConfigError, match="lambda must be > 0"):
        ValueEnsembleCost(ValueEnsembleCostConfig(lam=0.0), m, 10, 0.9, dev, torch.float32)
    with pytest.raises(ConfigError, match="K = 7 members asked for, the model has 6"):
        ValueEnsembleCost(ValueEnsembleCostConfig(members=7), m, 10, 0.9, dev, torch.float32)
    with pytest.raises(ConfigError, match="expects observations 'vel_acc'"):
        ValueEnsembleCost(ValueEnsembleCostConfig(obs="vel_acc"), m, 10, 0.9, dev, torch.float32)
    # through the named controller: a model on another observation set, a missing one, K, lambda
    other = ValueEnsemble(6, 6, (8, 8), obs_set="vel_acc")
    save_model(tmp_path / "va", other, kind="value_ensemble", gamma=0.9)
    with pytest.raises(CvmpcError, match="vel_acc"):
        make_controller("cvmpc", None, panda=panda, model=str(tmp_path / "va"))
    with pytest.raises(NotFoundError, match="nope"):
        make_controller("cvmpc", None, panda=panda, model=str(tmp_path / "nope"))
    with pytest.raises(ConfigError, match="K = 80 members asked for, the model has 6"):
        make_controller("cvmpc", None, panda=panda, model=str(model_dir))
    with pytest.raises(ConfigError, match="lambda must be > 0"):
        load_controller_spec("cvmpc", lam=-1.0)
    with pytest.raises(CvmpcError, match=r"cost_ensemble|kind"):
        make_controller("mpc-learned-cost", None, panda=panda, model=str(model_dir), members=6)
    ctrl = make_controller("cvmpc", None, panda=panda, model=str(model_dir), members=6)
    ctrl.reset(panda.config.home_q("center"))
    ctrl.set_goal(np.array([0.5, 0.2, 0.5]))
    r = ctrl.step(panda.config.home_q("center"), np.zeros(7))
    assert np.all(np.isfinite(r.command.q))
    spec = load_controller_spec("cvmpc")
    assert spec.value_ensemble is not None and dataclasses.replace(spec.value_ensemble).lam == 2.0  # the yaml


def test_weight_override(panda, model_dir: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """``weight`` (``cvmpc eval --weight``) scales the term; it is checked and recorded like lambda."""
    import json

    from cvmpc_ros.cli.main import main as cvmpc

    spec = load_controller_spec("cvmpc-pwp", weight=250.0, lam=5.0)
    ve = spec.value_ensemble
    assert ve is not None and ve.weight == 250.0 and ve.lam == 5.0 and ve.pessimism == "pwp"
    assert load_controller_spec("cvmpc").value_ensemble.weight == 20.0  # the yaml; type: ignore[union-attr]
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigError, match="weight must be > 0"):
            load_controller_spec("cvmpc", weight=bad)
    with pytest.raises(ConfigError, match=r"no value ensemble.*weight"):
        load_controller_spec("mpc-goal", weight=10.0)
    # the term is linear in the weight
    traj, H = _traj(panda)
    m = ValueEnsemble(9, 4, (8, 8), obs_set="rot", seed=1)
    dev = torch.device("cpu")
    t1 = ValueEnsembleCost(ValueEnsembleCostConfig(weight=1.0), m, H, 0.9, dev, torch.float32)(traj)
    t3 = ValueEnsembleCost(ValueEnsembleCostConfig(weight=3.0), m, H, 0.9, dev, torch.float32)(traj)
    torch.testing.assert_close(t3, 3.0 * t1)
    # through the CLI: a one-line error, and the override in the JSON
    assert cvmpc(["eval", "--controller", "mpc-friction", "--episodes", "1", "--weight", "10"]) == 2
    err = capsys.readouterr().err
    assert "no value ensemble" in err and "Traceback" not in err
    assert cvmpc(["eval", "--controller", "cvmpc", "--episodes", "1", "--weight", "0"]) == 2
    assert "weight must be > 0" in capsys.readouterr().err
    pytest.importorskip("mujoco")
    out = tmp_path / "r.json"
    assert cvmpc(["eval", "--controller", "cvmpc", "--episodes", "1", "--time-limit", "0.1", "--model",
                  str(model_dir), "--members", "6", "--lam", "5", "--weight", "400", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["weight"] == 400.0 and r["lam"] == 5.0 and r["members"] == 6


@pytest.mark.parametrize("stride", [1, 3])
def test_values_are_the_members_on_the_observed_steps(panda, stride: int) -> None:  # type: ignore[no-untyped-def]
    """values(): the first K members on the observation (vel_acc_rot: v, a, R row-major) of steps
    0, stride, 2 stride, ... — built as strided copies into the columns buffer — equal the
    ensemble's autograd forward on ``observe`` of the 24-vector states, twice (the buffer is reused)."""
    from cvmpc_ros.learning.observations import observe, state_from_tray

    traj, H = _traj(panda, n=7)
    m = ValueEnsemble(15, 6, (8, 8), obs_set="vel_acc_rot", seed=2)
    m.fit_normaliser(np.random.default_rng(1).normal(0.0, 0.5, (40, 15)))
    cost = ValueEnsembleCost(ValueEnsembleCostConfig(members=5, stride=stride, threads=2), m, H, 0.9,
                             torch.device("cpu"), torch.float32)
    t = traj.tray
    x = state_from_tray(t.p, t.R, t.v, t.w, t.a, t.alpha)[:, ::stride]  # (N, Hs, 24)
    ref = m(observe(x, "vel_acc_rot").reshape(-1, 15)).detach()[:5].reshape(5, 7, -1)
    assert ref.shape[-1] == len(range(0, H, stride))
    for _ in range(2):
        torch.testing.assert_close(cost.values(traj), ref, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("stride", [1, 3])
def test_bench_ensemble_counts_every_state_it_evaluates(stride: int) -> None:
    """``cvmpc bench``'s ensemble figures for the shipped cvmpc: at stride 1 the term evaluates
    exactly N x H states per step (stride 3: N x ceil(H / 3)), the FLOPs are 2 x the multiply-adds of
    all 80 members on those states, and the GFLOP/s is those FLOPs over the measured pass."""
    from cvmpc_ros.cli.bench import bench_ensemble, controller_spec

    spec = load_controller_spec("cvmpc")
    N, H = spec.mppi.num_particles, spec.mppi.horizon
    r = bench_ensemble("cpu", repeats=1, stride=stride, threads=1)
    assert (r["N"], r["H"], r["stride"], r["K"]) == (N, H, stride, 80)
    assert r["states"] == N * -(-H // stride) and (stride > 1 or r["states"] == N * H == 4000)
    assert r["flops"] == r["states"] * 2 * 80 * (15 * 32 + 32 * 32 + 32 * 1)
    assert r["gflops"] == pytest.approx(r["flops"] / (r["ms"] * 1e-3) / 1e9)
    assert controller_spec("cvmpc", stride=stride).value_ensemble.stride == stride  # type: ignore[union-attr]
    assert controller_spec("mpc-goal", stride=stride) == load_controller_spec("mpc-goal")
