"""The cheap paths of the braking tail against their per-state or torch definitions: the batched,
Jacobian-free tray kinematics (RobotModel.tray_states), the numpy sphere centres of the motion
bounds, and the tail's knots against the Hermite stop they sample. (No timings here: see
``cvmpc bench``.)"""

from __future__ import annotations

import copy
import pickle
import threading

import numpy as np
import pytest
import torch

from cvmpc_ros.control.braking import hermite_stop
from cvmpc_ros.control.factory import make_controller
from cvmpc_ros.control.motion_bounds import MotionBounds, MotionBoundsConfig
from cvmpc_ros.control.workspace import load_workspace
from cvmpc_ros.robot.collision_spheres import load_spheres

KEYS = ("p", "R", "v", "w", "a", "alpha")


def _states(model, rng, n):  # type: ignore[no-untyped-def]
    q = rng.uniform(model.q_lower, model.q_upper, size=(n, model.nq))
    return q, rng.normal(0.0, 1.0, (n, model.nq)), rng.normal(0.0, 3.0, (n, model.nq))


def _per_state(model, q, dq, ddq):  # type: ignore[no-untyped-def]
    rows = [model.tray_state(q[i], dq[i], ddq[i]) for i in range(len(q))]
    return {k: np.stack([r[k] for r in rows]) for k in KEYS}


def test_tray_states_equal_the_per_state_tray_state(robot_model, rng) -> None:  # type: ignore[no-untyped-def]
    """Random states of each robot profile, in one call and one state at a time, from strided
    (non-contiguous) arrays too: the stacked fields equal tray_state's (atol 1e-12)."""
    q, dq, ddq = _states(robot_model, rng, 30)
    ref = _per_state(robot_model, q, dq, ddq)
    for args in ((q, dq, ddq), (np.asfortranarray(q), dq[:, :], np.asfortranarray(ddq))):
        got = robot_model.tray_states(*args)
        assert set(got) == set(KEYS)
        for k in KEYS:
            assert got[k].shape == ref[k].shape
            np.testing.assert_allclose(got[k], ref[k], rtol=0.0, atol=1e-12, err_msg=k)
    one = robot_model.tray_states(q[3:4], dq[3:4], ddq[3:4])
    for k in KEYS:
        np.testing.assert_allclose(one[k][0], ref[k][3], rtol=0.0, atol=1e-12)
    empty = robot_model.tray_states(q[:0], dq[:0], ddq[:0])
    assert empty["p"].shape == (0, 3) and empty["R"].shape == (0, 3, 3)


def test_tray_states_per_thread_and_after_a_copy(panda, rng) -> None:  # type: ignore[no-untyped-def]
    """The reused pin.Data is per thread (threads compute the same states at once) and not part of
    the model's value: a pickled or deep-copied model computes the same and compares equal."""
    q, dq, ddq = _states(panda, rng, 20)
    ref = _per_state(panda, q, dq, ddq)
    errors: list[float] = []

    def work() -> None:
        for _ in range(20):
            got = panda.tray_states(q, dq, ddq)
            errors.append(max(float(np.abs(got[k] - ref[k]).max()) for k in KEYS))

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(errors) == 60 and max(errors) <= 1e-12
    for other in (pickle.loads(pickle.dumps(panda)), copy.deepcopy(panda)):
        assert other == panda
        got = other.tray_states(q, dq, ddq)
        for k in KEYS:
            np.testing.assert_allclose(got[k], ref[k], rtol=0.0, atol=1e-12)


def test_controller_tray_states_equal_the_per_state_ones(rng) -> None:  # type: ignore[no-untyped-def]
    """WaiterController.panda_tray_states (what the braking tail checks the object on): float64
    torch fields (M, ...) equal to tray_state's per state."""
    ctl = make_controller("mpc-goal", "cube")
    q, dq, ddq = _states(ctl.panda, rng, 12)
    ref = _per_state(ctl.panda, q, dq, ddq)
    st = ctl.panda_tray_states(q, dq, ddq)
    for k, x in zip(KEYS, st, strict=True):
        assert isinstance(x, torch.Tensor) and x.dtype == torch.float64
        np.testing.assert_allclose(x.numpy(), ref[k], rtol=0.0, atol=1e-12, err_msg=k)


def _excursions_torch(bounds: MotionBounds, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The former definition of MotionBounds.excursions: the torch sphere centres."""
    c = bounds.kin.centers(torch.from_numpy(np.array(q, dtype=np.float64))).numpy()
    tray = c[:, -1]
    box = np.max(np.maximum(np.maximum(bounds.lo - tray, tray - bounds.hi), 0.0), axis=1)
    radii = bounds.kin.radii.numpy()[: bounds.n_spheres]
    depth = np.maximum(bounds.floor - (c[:, : bounds.n_spheres, 2] - radii), 0.0)
    return box, depth


def test_numpy_sphere_centres_and_bounds_equal_the_torch_ones(robot_model, rng) -> None:  # type: ignore[no-untyped-def]
    """Random configurations and the home poses, with the default table and one that puts spheres
    below the floor: the numpy centres equal the torch centres, and the excursions / excess equal
    their torch definition (atol 1e-12), for 0, 1 and 44 states."""
    homes = [robot_model.config.home_q(s) for s in ("center", "left")]
    q = np.concatenate([homes, rng.uniform(robot_model.q_lower, robot_model.q_upper, size=(42, robot_model.nq))])
    excess = []
    for cfg in (MotionBoundsConfig(), MotionBoundsConfig(table_height=0.3)):
        bounds = MotionBounds(cfg, robot_model, load_spheres(None), load_workspace())
        for qs in (q, q[:1], q[:0]):
            np.testing.assert_allclose(bounds.kin.centers_numpy(qs),
                                       bounds.kin.centers(torch.from_numpy(qs)).numpy(), rtol=0.0, atol=1e-12)
            box, depth = bounds.excursions(qs)
            ref_box, ref_depth = _excursions_torch(bounds, qs)
            np.testing.assert_allclose(box, ref_box, rtol=0.0, atol=1e-12)
            np.testing.assert_allclose(depth, ref_depth, rtol=0.0, atol=1e-12)
        assert np.any(bounds.excursions(q)[1] > 0.0)
        excess.append(bounds.excess(q))
    assert np.any(np.concatenate(excess) > 0.0) and np.any(np.concatenate(excess) <= 0.0)  # both sides
    with pytest.raises(ValueError):
        bounds.kin.centers_numpy(q[0])


@pytest.mark.parametrize("name", ["mpc-friction", "mpc-goal"])
def test_braking_tail_knots_are_the_hermite_stop(name: str, rng) -> None:  # type: ignore[no-untyped-def]
    """With and without motion bounds, the tail's knots are exactly (bit for bit) those of
    hermite_stop at s = i / n for the chosen n, the last at rest."""
    ctl = make_controller(name, "cube")
    bounds = MotionBounds(MotionBoundsConfig(), ctl.panda, load_spheres(None), load_workspace())
    q_home = ctl.panda.config.home_q("center")
    for tail in (ctl.planner().tail, ctl.planner(bounds).tail):
        for _ in range(15):
            q0 = q_home + rng.normal(0.0, 0.2, 7)
            v0, a0 = rng.normal(0.0, 0.4, 7), rng.normal(0.0, 2.0, 7)
            q, v, a = tail(q0, v0, a0)
            n = len(q)
            qe, ve, ae, _ = hermite_stop(q0, v0, a0, n * tail.period, np.arange(1, n + 1) / n)
            ve[-1] = 0.0
            ae[-1] = 0.0
            np.testing.assert_array_equal(q, qe)
            np.testing.assert_array_equal(v, ve)
            np.testing.assert_array_equal(a, ae)
