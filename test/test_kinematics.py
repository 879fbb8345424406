"""The batched torch kinematics against Pinocchio on random states."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cvmpc_ros.control.costs.manipulability import yoshikawa
from cvmpc_ros.robot.kinematics import TrayKinematics, tilt_angle

N_STATES = 1000
TOL = {torch.float64: 1e-6, torch.float32: 1e-4}


def _random_states(panda, rng: np.random.Generator, n: int):  # type: ignore[no-untyped-def]
    lim = np.array(panda.config.limits.velocity)
    acc = np.array(panda.config.limits.acceleration)
    q = rng.uniform(panda.q_lower, panda.q_upper, (n, 7))
    dq = rng.uniform(-lim, lim, (n, 7))
    ddq = rng.uniform(-acc, acc, (n, 7))
    return q, dq, ddq


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_tray_state_matches_pinocchio(robot_model, rng, device, dtype) -> None:  # type: ignore[no-untyped-def]
    panda = robot_model  # every profile: the batched kinematics read any Pinocchio model
    q, dq, ddq = _random_states(panda, rng, N_STATES)
    kin = TrayKinematics(panda, dtype=dtype, device=device)

    def t(x: np.ndarray) -> torch.Tensor:
        return torch.tensor(x, dtype=dtype, device=device)

    st = kin(t(q), t(dq), t(ddq))
    jac = kin.jacobian(t(q))
    ours = {k: getattr(st, k).double().cpu().numpy() for k in ("p", "R", "v", "w", "a", "alpha")}
    ours["J"] = jac.double().cpu().numpy()
    worst = dict.fromkeys(ours, 0.0)
    for b in range(N_STATES):
        ref = panda.tray_state(q[b], dq[b], ddq[b])
        for k in worst:
            worst[k] = max(worst[k], float(np.abs(ours[k][b] - ref[k]).max()))
    tol = TOL[dtype]
    assert all(v <= tol for v in worst.values()), f"max abs error per quantity {worst} > {tol} ({dtype})"


def test_leading_shapes_and_broadcast(panda, rng) -> None:  # type: ignore[no-untyped-def]
    q, dq, ddq = _random_states(panda, rng, 24)
    kin = TrayKinematics(panda, dtype=torch.float64)
    flat = kin(torch.tensor(q), torch.tensor(dq), torch.tensor(ddq))
    shaped = kin(torch.tensor(q).reshape(2, 3, 4, 7), torch.tensor(dq).reshape(2, 3, 4, 7),
                 torch.tensor(ddq).reshape(2, 3, 4, 7))
    assert shaped.R.shape == (2, 3, 4, 3, 3) and shaped.a.shape == (2, 3, 4, 3)
    assert torch.allclose(shaped.a.reshape(-1, 3), flat.a)
    # Zero velocity broadcast from a single row.
    st0 = kin(torch.tensor(q), torch.zeros(7, dtype=torch.float64), torch.zeros(7, dtype=torch.float64))
    assert float(st0.v.abs().max()) == 0.0
    p, R = kin.pose(torch.tensor(q))
    assert torch.allclose(p, flat.p) and torch.allclose(R, flat.R)
    # one recursion for both: the same state as forward(), the same Jacobian as jacobian()
    st, J = kin.forward_with_jacobian(torch.tensor(q).reshape(4, 6, 7), torch.tensor(dq).reshape(4, 6, 7),
                                      torch.tensor(ddq).reshape(4, 6, 7))
    assert J.shape == (4, 6, 6, 7) and torch.allclose(st.alpha.reshape(-1, 3), flat.alpha)
    assert torch.allclose(J.reshape(-1, 6, 7), kin.jacobian(torch.tensor(q)))
    with pytest.raises(ValueError, match="last dimension 7"):
        kin(torch.zeros(3, 6), torch.zeros(3, 6), torch.zeros(3, 6))


def test_acceleration_is_the_derivative_of_velocity(panda, rng) -> None:  # type: ignore[no-untyped-def]
    """Independent of Pinocchio: d/dt of (v, w) along q(t) = q + dq t + ddq t^2/2 matches (a, alpha)."""
    q, dq, ddq = _random_states(panda, rng, 50)
    kin = TrayKinematics(panda, dtype=torch.float64)
    Q, DQ, DDQ = (torch.tensor(x) for x in (q, dq, ddq))
    h = 1e-6

    def vel(t: float) -> tuple[torch.Tensor, torch.Tensor]:
        st = kin(Q + DQ * t + 0.5 * DDQ * t * t, DQ + DDQ * t, DDQ)
        return st.v, st.w

    (vp, wp), (vm, wm) = vel(h), vel(-h)
    st = kin(Q, DQ, DDQ)
    err_a = float(((vp - vm) / (2 * h) - st.a).abs().max())
    err_al = float(((wp - wm) / (2 * h) - st.alpha).abs().max())
    assert err_a < 1e-5 and err_al < 1e-5, f"finite-difference mismatch a {err_a}, alpha {err_al}"


def test_home_configurations_level_and_well_conditioned(robot_model) -> None:  # type: ignore[no-untyped-def]
    """Every profile's starts: a level tray, far from singularities and from the position limits
    (the FR3's: its datasheet range)."""
    panda = robot_model
    kin = TrayKinematics(panda, dtype=torch.float64)
    for name, _q in panda.config.home:
        q = torch.tensor(panda.config.home_q(name))
        _, R = kin.pose(q)
        tilt = float(tilt_angle(R))
        J = kin.jacobian(q).numpy()
        manip = float(np.sqrt(np.linalg.det(J @ J.T)))
        margin = float(np.min(np.minimum(q.numpy() - panda.q_lower, panda.q_upper - q.numpy())))
        assert tilt < 1e-3, f"home '{name}' tray tilt {np.degrees(tilt):.4f} deg"
        assert manip > 0.05 and margin > 0.5, f"home '{name}': manipulability {manip:.3f}, margin {margin:.2f}"


def test_yoshikawa_is_sqrt_det_jjt(panda, rng) -> None:  # type: ignore[no-untyped-def]
    """The Gram-Schmidt manipulability equals sqrt(det(J J^T)) (numpy, float64), near singularities
    (elbow or wrist straight) included, and is 0 for a rank-deficient J."""
    q, _, _ = _random_states(panda, rng, 300)
    q[:50, 3] = -1e-3  # elbow near straight (just inside its limit)
    q[50:100, 5] = 1e-3  # wrist near straight
    kin = TrayKinematics(panda, dtype=torch.float64)
    J = kin.jacobian(torch.tensor(q))
    ref = np.sqrt(np.clip(np.linalg.det(J.numpy() @ J.numpy().transpose(0, 2, 1)), 0.0, None))
    ours = yoshikawa(J.reshape(30, 10, 6, 7)).reshape(-1).numpy()
    assert ref.min() < 1e-2 < ref.max()
    np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-12)
    J32 = J.float()
    np.testing.assert_allclose(yoshikawa(J32).double().numpy(), ref, rtol=0, atol=1e-6)
    dep = J[:5].clone()
    dep[:, 5] = 2.0 * dep[:, 4] - dep[:, 0]  # a row that is a combination of two others
    assert float(yoshikawa(dep).abs().max()) < 1e-12
