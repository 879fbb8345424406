"""The Panda rollout, named controllers and their bad-input errors; one closed-loop episode."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from cvmpc_ros.cli.main import main as cvmpc
from cvmpc_ros.control.approach_guide import ApproachGuideConfig
from cvmpc_ros.control.factory import make_controller
from cvmpc_ros.control.rollout import RolloutState
from cvmpc_ros.control.spec import controller_names, load_controller_spec
from cvmpc_ros.errors import ConfigError, InputError, NotFoundError


def test_rollout_integrates_linear_acceleration_ramps_exactly(panda) -> None:  # type: ignore[no-untyped-def]
    """Knot h+1 is the exact state after a constant-jerk ramp from a_{h-1} to a_h over dt_h: checked
    against a fine numerical integration of that piecewise-linear acceleration."""
    ctrl = make_controller("mpc-friction", "cube", panda=panda, dtype=torch.float64)
    r = ctrl.rollout
    q0 = torch.tensor(panda.config.home_q("center"))
    dq0 = torch.linspace(-0.2, 0.2, 7, dtype=torch.float64)
    a0 = torch.linspace(0.5, -0.5, 7, dtype=torch.float64)
    acts = torch.randn(3, r.horizon, 7, dtype=torch.float64)
    q, dq = r.integrate(q0, dq0, acts, a0)
    qe, dqe, a_prev = q0.expand(3, 7).clone(), dq0.expand(3, 7).clone(), a0.expand(3, 7).clone()
    n = 2000
    for h in range(r.horizon):
        dt = float(r.dt[h]) / n
        for i in range(n):  # midpoint rule on the ramp: exact for the velocity, O(dt^2) for the position
            s = (i + 0.5) / n
            a = a_prev + (acts[:, h] - a_prev) * s
            qe = qe + dt * dqe + 0.5 * dt * dt * a
            dqe = dqe + dt * a
        a_prev = acts[:, h]
        assert torch.allclose(dq[:, h], dqe, atol=1e-12) and torch.allclose(q[:, h], qe, atol=1e-9), h
    st = RolloutState(q=q0, dq=dq0, goal=torch.tensor([0.5, 0.2, 0.5], dtype=torch.float64), ddq=a0)
    terms = r.cost_terms(st, acts)
    assert set(terms) >= {"goal", "joint_limits", "stop", "friction_cone"}
    assert all(v.shape == (3, r.horizon) and bool(torch.isfinite(v).all()) for v in terms.values())


#: The cost terms every shipped controller builds and their nonzero weights (the fields ``weight``
#: and ``*_weight``), on top of which each has its own below. A change to a controller file, its
#: base or the loader that turns a term on or off or moves a weight fails this table: update it
#: on purpose.
COMMON_TERMS = {
    "goal": {"weight": 100.0, "terminal_weight": 300.0, "level_weight": 2000.0, "rest_weight": 50.0,
             "approach_weight": 300.0},
    "joint_limits": {"weight": 1000.0},
    "stop": {"weight": 100.0},
    "manipulability": {"weight": 30.0},
    "posture": {"weight": 1.0},
    "tray_velocity": {"limit_weight": 1000.0},
}
OWN_TERMS = {
    "cvmpc": {"value_ensemble": {"weight": 20.0}, "orientation": {"limit_weight": 100.0}},
    "cvmpc-pwp": {"value_ensemble": {"weight": 20.0}, "orientation": {"limit_weight": 100.0}},
    "mpc-biased": {"friction_cone": {"weight": 2000.0}},
    "mpc-friction": {"friction_cone": {"weight": 2000.0}},
    "mpc-goal": {},
    "mpc-learned-cost": {"value_ensemble": {"weight": 100.0}},
    "mpc-orientation": {"orientation": {"weight": 5000.0}},
}


def test_noise_basis_maps_unit_coordinates_to_tray_accelerations(panda) -> None:  # type: ignore[no-untyped-def]
    """PandaRollout.noise_basis M: W J M = [A (A + lambda^2 I)^-1 | 0] with A = (W J)(W J)^T, W = diag(1, 1, 1,
    rho, rho, rho), exactly, for Pinocchio's Jacobian J at a home pose and a random one (the first six
    coordinates are tray accelerations up to the damping, the last is self-motion); at the home pose
    J M is within 10 % of [diag(1, 1, 1, 1/rho, 1/rho, 1/rho) | 0], and M is well conditioned."""
    import pinocchio as pin

    ctrl = make_controller("mpc-friction", "cube", panda=panda, dtype=torch.float64)
    rho = ctrl.spec.rollout.basis_radius
    rng = np.random.default_rng(3)
    poses = (panda.config.home_q("center"), rng.uniform(panda.q_lower + 0.3, panda.q_upper - 0.3))
    for i, q in enumerate(poses):
        st = RolloutState(q=torch.tensor(q), dq=torch.zeros(7, dtype=torch.float64),
                          goal=torch.zeros(3, dtype=torch.float64))
        M = ctrl.rollout.noise_basis(st).numpy()
        data = panda.model.createData()
        pin.computeJointJacobians(panda.model, data, q)
        pin.updateFramePlacements(panda.model, data)
        J = pin.getFrameJacobian(panda.model, data, panda.tray_frame_id, pin.LOCAL_WORLD_ALIGNED)
        W = np.diag([1.0, 1.0, 1.0, rho, rho, rho])
        A = (W @ J) @ (W @ J).T
        lam = ctrl.spec.rollout.basis_damping
        assert np.allclose(W @ J @ M[:, :6], A @ np.linalg.inv(A + lam**2 * np.eye(6)), atol=1e-9)
        assert np.allclose(J @ M[:, 6], 0.0, atol=1e-9) and np.linalg.norm(M[:, 6]) == pytest.approx(1.0)
        assert np.linalg.cond(M) < 100.0
        if i == 0:  # the home pose, far from singular
            assert np.allclose(J @ M[:, :6], np.linalg.inv(W), atol=0.1)


def test_guide_actions_brake_every_joint_together_within_half_the_bounds(panda) -> None:  # type: ignore[no-untyped-def]
    """PandaRollout.guide_actions: guide k stops the arm from a random joint velocity along the start
    velocity's direction (every joint at the same fraction of its speed), at rest (< 1e-12 rad/s) once
    its braking ends and until the horizon's end, within 2^k times the shortest stop at half the
    action bounds plus one step; none exceeds half the bounds. With a start acceleration the stop is
    still exact."""
    ctrl = make_controller("mpc-friction", "cube", panda=panda, dtype=torch.float64)
    ro = ctrl.rollout
    rng = np.random.default_rng(5)
    q0 = torch.tensor(panda.config.home_q("center"))
    dq0 = torch.tensor(rng.uniform(-0.6, 0.6, 7))
    zero3 = torch.zeros(3, dtype=torch.float64)
    g = ro.guide_actions(RolloutState(q=q0, dq=dq0, goal=zero3), 3)
    assert g.shape == (3, ro.horizon, 7)
    lim = ro.action_bounds[1]
    assert bool((g.abs() <= 0.5 * lim + 1e-12).all())
    t0 = float((dq0.abs() / (0.5 * lim)).max())
    _, dq = ro.integrate(q0, dq0, g)
    for k in range(3):
        ratio = dq[k] / dq0  # (H, 7): the same fraction for every joint
        assert torch.allclose(ratio, ratio[:, :1].expand_as(ratio), atol=1e-12)
        rest = int((ratio[:, 0].abs() > 1e-12).nonzero().max()) + 1  # the first knot of the rest
        assert bool((dq[k, rest:].abs() < 1e-12).all()) and bool((g[k, rest:] == 0.0).all()), k
        assert float(ro.t[rest]) <= t0 * 2**k + 2 * float(ro.dt[rest]) and rest < ro.horizon - 1, k
        assert float(ratio[: rest - 1, 0].min()) > 0.0, k  # moving until then, no reversal
    a0 = torch.tensor(rng.uniform(-1.0, 1.0, 7))
    g = ro.guide_actions(RolloutState(q=q0, dq=dq0, goal=zero3, ddq=a0), 2)
    _, dq = ro.integrate(q0, dq0, g, a0)
    assert bool((dq[:, -1].abs() < 1e-12).all())
    assert torch.equal(ro.guide_actions(RolloutState(q=q0, dq=torch.zeros(7, dtype=torch.float64), goal=zero3), 2),
                       torch.zeros(2, ro.horizon, 7, dtype=torch.float64))


def test_every_shipped_controller_builds_its_cost_terms(panda) -> None:  # type: ignore[no-untyped-def]
    """The terms each shipped controller actually builds (by their ``name``), with their weights."""
    assert controller_names() == sorted(OWN_TERMS)
    for n in controller_names():
        ctrl = make_controller(n, "cube", panda=panda)
        built = {c.name: {f.name: getattr(c.cfg, f.name) for f in dataclasses.fields(c.cfg)  # type: ignore[attr-defined]
                          if (f.name == "weight" or f.name.endswith("_weight")) and getattr(c.cfg, f.name)}
                 for c in ctrl.rollout.costs}
        assert len(built) == len(ctrl.rollout.costs), n  # one term of each name
        assert built == {**COMMON_TERMS, **OWN_TERMS[n]}, n
        assert ctrl.spec.description, n
        # how every one samples: joint-space noise (shaped_noise off), two iterations per period (CV-MPC
        # one, with V at every step), four guide particles; and the approach's yaw price (the
        # demonstrators 0.2 m, the rest 0.5 m)
        mp = ctrl.spec.mppi
        cv = n in ("cvmpc", "cvmpc-pwp")
        assert (mp.shaped_noise, mp.iterations, mp.guide_particles) == (False, 1 if cv else 2, 4), n
        ve = ctrl.spec.value_ensemble
        assert ve is None or ve.stride == (1 if cv else 2), n
        # and the tray-speed limit it prices (CV-MPC 0.7 m/s, the rest 1.2 m/s; 2 rad/s for all)
        tv = ctrl.spec.tray_velocity
        assert (tv.linear_limit, tv.angular_limit) == (0.7 if cv else 1.2, 2.0), n  # type: ignore[union-attr]
        assert ctrl.spec.goal.approach_radius == (0.2 if n in ("mpc-friction", "mpc-biased") else 0.5), n
        # the approach guide is on in every one, with _base.yaml's values (docs/agile-motion.md, sessions 9
        # and 12), and the goal profile it follows: 2.5 m/s^2, 1 m/s
        assert ctrl.spec.approach_guide == ApproachGuideConfig(0.15, 2.5, 0.2, 0.2, 0.2), n
        assert (ctrl.spec.goal.approach_acceleration, ctrl.spec.goal.approach_speed) == (2.5, 1.0), n
        guide = ctrl.rollout.approach_guide
        assert guide is not None and guide.cfg is ctrl.spec.approach_guide, n
    assert load_controller_spec("cvmpc").orientation.tilt_limit == 14.0  # type: ignore[union-attr]
    assert load_controller_spec("mpc-biased").nominal.mu == 0.6
    assert load_controller_spec("mpc-friction").nominal.mu is None
    assert load_controller_spec("cvmpc-pwp").value_ensemble.pessimism == "pwp"  # type: ignore[union-attr]


def test_bad_inputs(panda, tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(NotFoundError, match="mpc-friction"):
        make_controller("no-such-controller", "cube", panda=panda)
    with pytest.raises(NotFoundError, match="cube"):
        make_controller("mpc-friction", "no-such-object", panda=panda)
    bad = tmp_path / "bad.yaml"
    bad.write_text("mppi: {num_particles: -3}\n")
    with pytest.raises(ConfigError, match=r"mppi.num_particles.*bad.yaml"):
        load_controller_spec(bad)
    bad.write_text("goal: {wieght: 3}\n")
    with pytest.raises(ConfigError, match=r"goal.wieght"):
        load_controller_spec(bad)
    ctrl = make_controller("mpc-friction", "cube", panda=panda)
    with pytest.raises(InputError, match="outside the workspace"):
        ctrl.set_goal(np.array([2.0, 0.0, 0.5]))
    with pytest.raises(InputError, match="not finite"):
        ctrl.set_goal(np.array([0.5, np.nan, 0.5]))
    ctrl.set_goal(np.array([0.5, 0.2, 0.5]))
    with pytest.raises(InputError, match="non-finite joint state"):
        ctrl.step(np.full(7, np.nan), np.zeros(7))


def test_cli_errors_are_one_line(capsys) -> None:  # type: ignore[no-untyped-def]
    assert cvmpc(["eval", "--controller", "nope", "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "unknown controller 'nope'" in err and "Traceback" not in err
    assert cvmpc(["eval", "--controller", "mpc-friction", "--object", "nope", "--episodes", "1"]) == 2
    assert "unknown object 'nope'" in capsys.readouterr().err


def test_eval_one_episode_json(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A real closed-loop episode: MPC + MuJoCo, judged by ground truth, written as the documented JSON."""
    pytest.importorskip("mujoco")
    import json

    out = tmp_path / "r.json"
    png = tmp_path / "r.png"
    assert cvmpc(["eval", "--controller", "mpc-friction", "--episodes", "1", "--seed", "3",
                  "--json", str(out), "--plot", str(png)]) == 0
    r = json.loads(out.read_text())
    assert {"controller", "object", "seed", "n_episodes", "success_rate", "metrics", "episodes"} <= set(r)
    assert r["motion_bounds"] is True  # the loop runs the controller node's motion bounds by default
    assert set(r["metrics"]) >= {"alpha_max_deg", "v_max", "omega_max", "step_ms"}
    ep = r["episodes"][0]
    assert {"goal", "success", "reached", "slip_m", "time_s", "alpha_max_deg", "v_max", "omega_max"} <= set(ep)
    assert ep["success"], f"the demonstrator failed a single episode: {ep}"
    assert ep["slip_m"] < 0.02 and ep["v_max"] > 0.2, ep
    assert png.stat().st_size > 10_000


def test_unavailable_device_is_a_one_line_error(panda, capsys) -> None:  # type: ignore[no-untyped-def]
    """--device cuda where torch has no CUDA (and a device that is no torch device): one line, exit 2."""
    from cvmpc_ros.devices import check_device

    assert check_device("cpu") == torch.device("cpu")
    with pytest.raises(InputError, match="'tpu'"):
        check_device("tpu")
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    with pytest.raises(InputError, match=r"device 'cuda'.*not available"):
        make_controller("mpc-goal", "cube", panda=panda, device="cuda")
    assert cvmpc(["eval", "--controller", "mpc-goal", "--episodes", "1", "--device", "cuda"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cuda" in err[0], err
