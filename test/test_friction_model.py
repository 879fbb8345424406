"""The friction-cone model: analytic checks and agreement with the MuJoCo simulator."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cvmpc_ros.control.friction import GRAVITY, FrictionConeModel, FrictionModelConfig
from cvmpc_ros.control.vector_ops import rotate_back
from cvmpc_ros.objects import load_object
from cvmpc_ros.robot.kinematics import TrayKinematics, TrayState


def _static(a: list[float], R: np.ndarray | None = None) -> TrayState:
    z = torch.zeros(3, dtype=torch.float64)
    Rt = torch.eye(3, dtype=torch.float64) if R is None else torch.tensor(R)
    return TrayState(p=z, R=Rt, v=z, w=z, a=torch.tensor(a, dtype=torch.float64), alpha=z)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_rotate_back_is_the_transposed_rotation_applied(dtype: torch.dtype) -> None:
    """rotate_back(R, x) = R^T x for a batch, as the friction model's tray-frame motion needs it."""
    g = torch.Generator().manual_seed(0)
    A = torch.randn(50, 4, 3, 3, generator=g, dtype=torch.float64)
    R = torch.linalg.qr(A).Q.to(dtype)  # (50, 4, 3, 3) orthonormal
    x = torch.randn(50, 4, 3, generator=g, dtype=torch.float64).to(dtype)
    got = rotate_back(R, x)
    assert got.shape == x.shape and got.dtype == dtype
    torch.testing.assert_close(got, (R.transpose(-1, -2) @ x.unsqueeze(-1)).squeeze(-1))
    torch.testing.assert_close(torch.linalg.vector_norm(got, dim=-1), torch.linalg.vector_norm(x, dim=-1))


@pytest.mark.parametrize("mu", [0.2, 0.3, 0.5])
def test_proportional_split_is_the_exact_translational_slip_condition(mu: float) -> None:
    obj = load_object("cube").with_properties(mu=mu)
    m = FrictionConeModel(obj, dtype=torch.float64)
    for frac, expect in ((0.95, False), (1.05, True)):
        v = float(m.violation(_static([frac * mu * GRAVITY, 0.0, 0.0])))
        assert (v > 0) == expect, f"mu {mu}: horizontal {frac} mu g gives violation {v}"
    # Tilted static tray: slides iff tan(theta) > mu.
    for frac, expect in ((0.95, False), (1.05, True)):
        th = np.arctan(frac * mu)
        R = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
        v = float(m.violation(_static([0.0, 0.0, 0.0], R)))
        assert (v > 0) == expect, f"mu {mu}: tilt tan={frac} mu gives violation {v}"


def test_wrench_balances_and_pinv_matches_grasp_matrix() -> None:
    obj = load_object("offset_cube")  # CoM off-centre: asymmetric loads
    rng = np.random.default_rng(0)
    for dist in ("proportional", "pinv"):
        m = FrictionConeModel(obj, FrictionModelConfig(distribution=dist), dtype=torch.float64)
        pts = torch.tensor(obj.contact_points(m.cfg.contact_inset, m.cfg.rim_points))
        com = torch.tensor(obj.com)
        for _ in range(20):
            st = TrayState(p=torch.zeros(3, dtype=torch.float64), R=torch.eye(3, dtype=torch.float64),
                           v=torch.zeros(3, dtype=torch.float64), w=torch.tensor(rng.normal(0, 1, 3)),
                           a=torch.tensor(rng.normal(0, 2, 3)), alpha=torch.tensor(rng.normal(0, 3, 3)))
            w = m.contact_wrench(st)
            F = m.contact_forces(st)
            f_sum = F.sum(0)
            tau = torch.linalg.cross(pts - com, F, dim=-1).sum(0)
            err = float(torch.cat([f_sum - w[:3], tau - w[3:]]).abs().max())
            assert err < 1e-9, f"{dist}: contact forces do not reproduce the wrench (error {err})"


def test_cost_agrees_with_simulator_slip() -> None:
    """Bang-bang joint motions of random direction and size: predicted violation vs simulated slip.

    Each motion holds a joint acceleration per 20 ms period (accelerate, decelerate, stop), exactly
    integrated; the simulator tracks it sampled at every 1 kHz physics step (:meth:`Simulator.track`).
    """
    pytest.importorskip("mujoco")
    from cvmpc_ros.robot.model import build_panda_model
    from sim_bridge.simulator import Simulator

    panda = build_panda_model()
    kin = TrayKinematics(panda, dtype=torch.float64)
    obj = load_object("cube")
    model = FrictionConeModel(obj, dtype=torch.float64)
    sim = Simulator(obj)
    rng = np.random.default_rng(7)
    dt, n_half = 0.02, 12
    n_sub = sim.substeps
    tau = dt / n_sub * np.arange(n_sub)[:, None]  # [s] physics-step start times within a period
    agree, cases = 0, []
    for k in range(24):
        u = rng.normal(size=7)
        u /= np.linalg.norm(u)
        scale = rng.uniform(0.5, 8.0)
        res = sim.reset(start="center")
        q, dq = res.q.copy(), np.zeros(7)
        viol = 0.0
        for step in range(3 * n_half):
            ddq = scale * u * (1.0 if step < n_half else -1.0)
            if step >= 2 * n_half:
                ddq = -dq / dt  # stop
            q_tgt = q + dq * tau + 0.5 * ddq * tau ** 2
            dq_tgt = dq + ddq * tau
            q, dq = q + dq * dt + 0.5 * ddq * dt * dt, dq + ddq * dt
            if step >= 2 * n_half:
                dq = np.zeros(7)
            for qs, dqs in ((q_tgt[0], dq_tgt[0]), (q, dq)):  # both ends of the period
                st = kin(torch.tensor(qs), torch.tensor(dqs), torch.tensor(ddq))
                viol = max(viol, float(model.violation(st)))
            res = sim.track(q_tgt, dq_tgt, np.broadcast_to(ddq, (n_sub, 7)))
        predicted = viol > 0.0
        slipped = res.slip > 0.002 or res.tipped
        agree += int(predicted == slipped)
        cases.append((k, round(scale, 2), round(viol, 4), round(res.slip * 1e3, 2), predicted == slipped))
    rate = agree / len(cases)
    assert rate >= 0.9, f"agreement {rate:.2f} < 0.90; (case, |ddq|, violation, slip mm, agree): {cases}"
