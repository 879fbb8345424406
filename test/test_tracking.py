"""The simulated robot's tracking modes: gravity compensation, franka_pid vs computed torque, config."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

from cvmpc_ros.control.joint_trajectory import rolling
from cvmpc_ros.errors import ConfigError
from cvmpc_ros.paths import config_dir
from sim_bridge.joint_controller import JointController
from sim_bridge.simulator import Simulator
from sim_bridge.tracking import FrankaPid, FrankaPidConfig, GravityTorque, TrackingConfig, load_tracking_config

#: [s] the smooth test trajectory: a minimum-jerk move of AMPLITUDE [rad], then 0.5 s at rest
MOVE_SECONDS, REST_SECONDS = 2.0, 0.5
AMPLITUDE = np.array([0.5, -0.4, 0.4, 0.5, 0.6, 0.5, 0.8])


def min_jerk(q0: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, 7) q, dq, ddq of the move from q0 at times t [s] (held at the end)."""
    T = MOVE_SECONDS
    s = np.clip(np.asarray(t, dtype=np.float64) / T, 0.0, 1.0)[:, None]
    p = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    v = (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / T
    a = (60 * s - 180 * s ** 2 + 120 * s ** 3) / T ** 2
    return q0 + AMPLITUDE * p, AMPLITUDE * v, AMPLITUDE * a


def _executor(sim: Simulator):  # type: ignore[no-untyped-def]
    from sim_bridge.bench import executor

    return executor(sim)


def follow_min_jerk(mode: str) -> tuple[np.ndarray, Simulator]:
    """|q - q_desired| (n, 7) [rad] at every physics step of the smooth move through the JTC."""
    sim = Simulator("cube", tracking=mode)
    r0 = sim.reset()
    T = sim.config.control_period
    m = round((MOVE_SECONDS + REST_SECONDS) / T)
    ex = _executor(sim)
    ex.receive(rolling(0.0, T, *min_jerk(r0.q, T * np.arange(1, m + 1))), sim.time)
    errs = []
    for _ in range(m * sim.substeps):
        r = sim.follow(ex, 1)
        errs.append(r.q - min_jerk(r0.q, np.array([r.time]))[0][0])
    assert not r.fallen and r.slip < 0.01, f"{mode}: the smooth move lost the cube (slip {r.slip})"
    return np.abs(np.array(errs)), sim


def test_gravity_torque_is_the_bias_at_zero_velocity(rng: np.random.Generator) -> None:
    sim = Simulator("cube")
    m, d = sim.model, sim.data
    dof = sim.scene.robot_dof
    grav = GravityTorque(m, dof)
    root = m.body_rootid[m.body("panda_link0").id]
    robot = [b for b in range(1, m.nbody) if m.body_rootid[b] == root]
    assert sim.scene.tray_body in robot and sim.scene.object_body not in robot
    jac = np.zeros((3, m.nv))
    for _ in range(10):
        d.qpos[sim.scene.robot_qpos] = sim.panda_cfg.home_q("center") + rng.normal(0.0, 0.4, 7)
        d.qvel[:] = rng.normal(0.0, 1.5, m.nv)
        mujoco.mj_forward(m, d)
        qvel, cvel, bias = d.qvel.copy(), d.cvel.copy(), d.qfrc_bias.copy()
        g = grav(d)
        assert np.array_equal(d.qvel, qvel) and np.array_equal(d.cvel, cvel), "the call changed data"
        rest = mujoco.MjData(m)
        rest.qpos[:] = d.qpos
        mujoco.mj_forward(m, rest)
        assert np.abs(g - rest.qfrc_bias[dof]).max() < 1e-10, f"{g} vs qfrc_bias at rest {rest.qfrc_bias[dof]}"
        assert np.abs(g - bias[dof]).max() > 1e-3, "the velocity terms were not removed"
        # independently: minus the generalized force of gravity on the robot's bodies (tray included)
        ref = np.zeros(m.nv)
        for b in robot:
            mujoco.mj_jacBodyCom(m, d, jac, None, b)
            ref -= m.body_mass[b] * (jac.T @ m.opt.gravity)
        assert np.abs(g - ref[dof]).max() < 1e-10, f"{g} vs sum of body weights {ref[dof]}"


@pytest.mark.parametrize("gravity_compensation", [True, False])
def test_franka_pid_holds_a_pose(gravity_compensation: bool) -> None:
    cfg = TrackingConfig(mode="franka_pid", franka_pid=FrankaPidConfig(gravity_compensation=gravity_compensation))
    sim = Simulator("cube", tracking_config=cfg)
    assert isinstance(sim.controller, FrankaPid)
    r0 = sim.reset()
    ex = _executor(sim)  # the JTC holding the reset pose
    r = sim.follow(ex, 1000)
    err, speed = float(np.abs(r.q - r0.q).max()), float(np.abs(r.dq).max())
    if gravity_compensation:
        # only the uncompensated object (50 g) pulls: a sub-mrad offset, at rest
        assert err < 1.5e-3 and speed < 1e-3, f"franka_pid: holding still, error {err:.2e} rad, |dq| {speed:.2e}"
        assert r.slip < 1e-3 and not r.saturated.any(), f"slip {r.slip}, saturated {r.saturated}"
    else:
        assert err > 0.05, f"without gravity compensation the PD alone should sag, error {err:.2e} rad"


def test_franka_pid_tracks_a_smooth_trajectory_less_tightly_than_computed_torque() -> None:
    ct, sim_ct = follow_min_jerk("computed_torque")
    pid, sim_pid = follow_min_jerk("franka_pid")
    assert isinstance(sim_ct.controller, JointController) and isinstance(sim_pid.controller, FrankaPid)
    ct_max, pid_max = float(ct.max()), float(pid.max())
    msg = (f"max joint error: computed_torque {ct_max:.2e} rad, franka_pid {pid_max:.2e} rad "
           f"(per joint {pid.max(axis=0).round(4).tolist()})")
    assert ct_max < 5e-4, msg
    assert 2e-3 < pid_max < 1.5e-2, msg
    assert pid_max > 10 * ct_max, msg
    settled = float(pid[-100:].max())  # the last 0.1 s of the rest phase
    assert settled < 1.5e-3, f"franka_pid after 0.5 s at rest: error {settled:.2e} rad"


@pytest.mark.parametrize("mode", ["computed_torque", "franka_pid"])
def test_follow_equals_track_with_presampled_targets(mode: str) -> None:
    sim = Simulator("cube", tracking=mode)
    r0 = sim.reset()
    T, n = sim.config.control_period, 800
    traj = rolling(0.0, T, *min_jerk(r0.q, T * np.arange(1, round(MOVE_SECONDS / T) + 1)))
    ex = _executor(sim)
    ex.receive(traj, sim.time)
    # interpolate_from_desired_state: the targets do not depend on the measured state
    q_t, dq_t, ddq_t = ex.run(sim.time, n, r0.q, r0.dq)
    a = sim.track(q_t, dq_t, ddq_t)
    sim.reset()
    ex = _executor(sim)
    ex.receive(traj, sim.time)
    b = sim.follow(ex, n)
    assert a.time == pytest.approx(b.time, abs=1e-12)
    dq_err = float(np.abs(a.q - b.q).max())
    assert dq_err < 1e-10 and np.abs(a.dq - b.dq).max() < 1e-8, f"follow vs track: q differs by {dq_err:.2e}"
    assert np.allclose(a.ddq_cmd, b.ddq_cmd, atol=1e-8) and np.allclose(b.ddq_cmd, ddq_t[-1], atol=1e-8)
    assert float(np.abs(b.q - r0.q).max()) > 0.05, "the trajectory barely moved the arm"


def test_tracking_config_errors_name_field_and_file(tmp_path: Path) -> None:
    base = yaml.safe_load((config_dir() / "sim.yaml").read_text())
    cases = [
        ({"mode": "stiff"}, "tracking.mode"),
        ({"mode": 3}, "tracking.mode"),
        ({"franka_pid": {"p": [600.0] * 6}}, "tracking.franka_pid.p"),
        ({"franka_pid": {"p": [0.0] * 7}}, "tracking.franka_pid.p[0]"),
        ({"franka_pid": {"d": [30.0] * 6 + [-1.0]}}, "tracking.franka_pid.d[6]"),
        ({"franka_pid": {"i": "none"}}, "tracking.franka_pid.i"),
        ({"franka_pid": {"i_clamp": [float("nan")] * 7}}, "tracking.franka_pid.i_clamp[0]"),
        ({"franka_pid": {"gravity_compensation": "yes"}}, "tracking.franka_pid.gravity_compensation"),
        ("franka_pid", "tracking"),
    ]
    for change, field in cases:
        data = yaml.safe_load(yaml.safe_dump(base))
        if isinstance(change, dict):
            for k, v in change.items():
                if isinstance(v, dict):
                    data["tracking"][k].update(v)
                else:
                    data["tracking"][k] = v
        else:
            data["tracking"] = change
        p = tmp_path / "sim.yaml"
        p.write_text(yaml.safe_dump(data))
        with pytest.raises(ConfigError) as info:
            load_tracking_config(p)
        assert info.value.field == field and info.value.path == p, f"{change}: {info.value}"
    # the shipped file and the defaults agree; a file without the section gives the defaults
    shipped = load_tracking_config()
    assert shipped.mode == "computed_torque" and shipped.franka_pid == TrackingConfig().franka_pid
    data = yaml.safe_load(yaml.safe_dump(base))
    del data["tracking"]
    p.write_text(yaml.safe_dump(data))
    assert load_tracking_config(p).franka_pid == TrackingConfig().franka_pid
    data["tracking"] = {"mode": "franka_pid"}
    p.write_text(yaml.safe_dump(data))
    sim = Simulator(tracking_config=load_tracking_config(p))
    assert sim.tracking == "franka_pid" and isinstance(sim.controller, FrankaPid)
    sim = Simulator(tracking="computed_torque", tracking_config=load_tracking_config(p))
    assert isinstance(sim.controller, JointController)


def test_unknown_tracking_mode_lists_the_choices() -> None:
    with pytest.raises(ConfigError) as info:
        Simulator(tracking="impedance")
    msg = str(info.value)
    assert "computed_torque" in msg and "franka_pid" in msg and info.value.field == "tracking", msg
