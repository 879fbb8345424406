"""The lockstep simulator: determinism, reset, input validation, joint tracking, ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from cvmpc_ros.errors import ConfigError, InputError, NotFoundError
from cvmpc_ros.objects import ObjectSpec
from cvmpc_ros.paths import config_dir
from cvmpc_ros.robot.model import PandaModel
from sim_bridge.bench import bench_physics, fast_trajectory, tracking_report
from sim_bridge.joint_controller import load_joint_controller_config
from sim_bridge.scene import load_physics_config
from sim_bridge.simulator import Simulator, StepResult, consistent_command, load_simulator_config

#: [rad] bounds on the joint tracking error over the fast 5 s trajectory (0.8 x velocity and
#: acceleration limits), measured at the end of every control period against q_des.
MAX_TRACKING_ERROR = 1e-3
RMS_TRACKING_ERROR = 2e-4


@pytest.fixture(scope="module")
def sim() -> Simulator:
    return Simulator("cube")


def gentle(sim: Simulator, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """n commands of a smooth random joint motion from the current state (the object stays)."""
    r = np.random.default_rng(seed)
    q = sim.result().q.copy()
    dq = np.zeros(7)
    T = sim.config.control_period
    cmds = []
    for k in range(n):
        ddq = 1.5 * np.sin(0.3 * k + r.uniform(0, 2 * np.pi, 7)) - 2.0 * dq  # bounded, damped
        dq = dq + ddq * T
        q = q + dq * T
        cmds.append((q.copy(), dq.copy(), ddq.copy()))
    return cmds


def _same(a: StepResult, b: StepResult) -> bool:
    return bool(a.time == b.time and np.array_equal(a.q, b.q) and np.array_equal(a.dq, b.dq)
                and np.array_equal(a.object_pos, b.object_pos) and np.array_equal(a.object_quat, b.object_quat))


def test_deterministic_for_a_seed(sim: Simulator) -> None:
    sim.reset(seed=7)
    cmds = gentle(sim, 40, seed=3)
    first = [sim.step(c) for c in cmds]
    other = Simulator("cube")
    other.reset(seed=7)
    second = [other.step(c) for c in cmds]
    bad = [k for k, (a, b) in enumerate(zip(first, second, strict=True)) if not _same(a, b)]
    assert not bad, f"trajectories differ at periods {bad[:5]} (max q diff "\
        f"{max(np.abs(first[k].q - second[k].q).max() for k in bad):.3e} rad)"
    assert first[-1].slip < 1e-3 and not first[-1].fallen, f"gentle motion slipped {first[-1].slip} m"


def test_reset_puts_everything_back(sim: Simulator) -> None:
    r0 = sim.reset(seed=1)
    cmds = gentle(sim, 30, seed=5)
    run1 = [sim.step(c) for c in cmds]
    assert run1[-1].time == pytest.approx(30 * 0.02), f"time {run1[-1].time}"
    moved = float(np.abs(run1[-1].q - r0.q).max())
    assert moved > 1e-2, f"the commands barely moved the arm ({moved} rad)"
    r1 = sim.reset(seed=1)
    assert _same(r0, r1) and r1.time == 0.0 and r1.slip == 0.0, f"reset state differs: {r0} vs {r1}"
    assert np.array_equal(r1.dq, np.zeros(7)), f"dq after reset {r1.dq}"
    run2 = [sim.step(c) for c in cmds]
    assert all(_same(a, b) for a, b in zip(run1, run2, strict=True)), "a rerun after reset differs"


@pytest.mark.parametrize(
    "bad",
    [
        lambda q: (q + np.nan, np.zeros(7), np.zeros(7)),
        lambda q: (q, np.full(7, np.inf), np.zeros(7)),
        lambda q: (q, np.zeros(7), np.array([0, 0, 0, -np.inf, 0, 0, 0.0])),
        lambda q: (q[:6], np.zeros(7), np.zeros(7)),
        lambda q: (q, np.zeros(7)),
        lambda q: "not a command",
    ],
)
def test_rejects_bad_commands(sim: Simulator, bad) -> None:  # type: ignore[no-untyped-def]
    r0 = sim.reset()
    with pytest.raises(InputError):
        sim.step(bad(r0.q))
    assert sim.time == 0.0 and np.array_equal(sim.result().q, r0.q), "a rejected command changed the state"


def test_reset_starts_and_objects(sim: Simulator, panda: PandaModel) -> None:
    for start in ("center", "left"):
        r = sim.reset(start=start)
        z = r.tray_quat
        ref = panda.tray_state(r.q, np.zeros(7), np.zeros(7))
        assert np.linalg.norm(r.tray_pos - ref["p"]) < 1e-9, f"{start}: tray {r.tray_pos} vs {ref['p']}"
        assert abs(ref["R"][2, 2] - 1.0) < 1e-6, f"{start}: tray not level, R_zz {ref['R'][2, 2]} ({z})"
        assert np.abs(r.object_pos).max() < 1e-12 and r.slip == 0.0, f"{start}: object at {r.object_pos}"
    q = sim.panda_cfg.home_q("left") + 0.05
    r = sim.reset(start=q)
    assert np.allclose(r.q, q), f"start q {r.q} vs {q}"
    r = sim.reset(object="can")
    assert sim.object.name == "can" and r.object_pos[2] == pytest.approx(0.0, abs=1e-12), f"{r.object_pos}"
    with pytest.raises(InputError):
        sim.reset(start=np.full(7, 10.0))
    with pytest.raises(InputError):
        sim.reset(start=[0.0, 0.0])
    with pytest.raises(ConfigError):
        sim.reset(start="nowhere")
    with pytest.raises(NotFoundError):
        sim.reset(object="no_such_object")
    sim.reset(object="cube")


def test_hold_keeps_object(sim: Simulator) -> None:
    r0 = sim.reset()
    for _ in range(25):
        r = sim.step((r0.q, np.zeros(7), np.zeros(7)))
    err = float(np.abs(r.q - r0.q).max())
    assert r.slip < 1e-3 and not (r.tipped or r.fallen), f"slip {r.slip * 1e3:.4f} mm in 0.5 s holding still"
    assert err < 1e-3, f"holding still, joint error {err:.2e} rad"


def test_tracking_error_on_fast_trajectory() -> None:
    rep = tracking_report(seed=0)
    mx, rms = rep["max_error_rad"], rep["rms_error_rad"]
    assert isinstance(mx, float) and isinstance(rms, float)
    msg = (f"fast 5 s trajectory: max {mx:.3e} rad, RMS {rms:.3e} rad (bounds {MAX_TRACKING_ERROR}, "
           f"{RMS_TRACKING_ERROR}); per joint max {rep['max_error_per_joint_rad']}")
    assert mx < MAX_TRACKING_ERROR and rms < RMS_TRACKING_ERROR, msg
    assert rep["saturated_periods"] == 0, f"torque limits hit in {rep['saturated_periods']} periods"


def test_fast_trajectory_reaches_limits_and_throws_the_object(sim: Simulator) -> None:
    sim.reset()
    cmds = fast_trajectory(sim)
    dq = np.abs(np.array([c[1] for c in cmds])).max(axis=0)
    vmax = np.array(sim.panda_cfg.limits.velocity)
    assert np.all(dq > 0.75 * vmax) and np.all(dq <= vmax), f"peak |dq| {dq} vs limits {vmax}"
    flags = [sim.step(c) for c in cmds]
    first_bad = next((k for k, r in enumerate(flags) if r.slip > 0.02), None)
    assert first_bad is not None and flags[-1].fallen, "a near-limit trajectory must throw the cube off"
    assert flags[-1].slip > 0.02, f"slip {flags[-1].slip}"


def _acceleration_deviation(sim: Simulator, consistent: bool) -> float:
    """Max |measured - commanded ddq| [rad/s^2] over a smooth 0.6 s motion (after 0.1 s)."""
    r = sim.reset()
    q, dq = r.q.copy(), np.zeros(7)
    T, h = sim.config.control_period, sim.physics.timestep
    signs = np.array([1, 1, -1, 1, -1, 1, 1.0])
    devs = []
    for k in range(30):
        ddq = 2.0 * signs * np.sin(4.0 * k * T)
        if consistent:
            q, dq, _ = consistent_command(q, dq, ddq, T, h)
        else:  # semi-implicit Euler at the coarse period
            dq = dq + T * ddq
            q = q + T * dq
        devs.append(float(np.abs(sim.step((q, dq, ddq)).ddq - ddq).max()))
    return max(devs[5:])


def test_measured_acceleration_follows_command() -> None:
    light = Simulator(ObjectSpec("feather", "box", (0.05, 0.05, 0.05), 1e-4, 0.3))
    exact = _acceleration_deviation(light, consistent=True)
    coarse = _acceleration_deviation(light, consistent=False)
    assert exact < 0.05, f"consistent commands: measured ddq deviates by {exact:.4f} rad/s^2 (ddq up to 2)"
    assert coarse < 0.5, f"coarse semi-implicit commands: ddq deviates by {coarse:.4f} rad/s^2 (ddq up to 2)"


def test_bench_physics_reports_speed() -> None:
    rep = bench_physics(1.0)
    assert set(rep) >= {"realtime_factor", "physics_steps_per_s"}, f"{rep}"
    # >= 20x is the target on an idle core; the shared CI machine only has to show it runs fast
    assert rep["realtime_factor"] > 5.0, f"realtime factor {rep['realtime_factor']:.1f}"
    assert rep["physics_steps_per_s"] == pytest.approx(1000 * rep["realtime_factor"]), f"{rep}"


def test_sim_config_errors_name_field_and_file(tmp_path: Path) -> None:
    base = yaml.safe_load((config_dir() / "sim.yaml").read_text())
    cases = [
        (("physics", "cone"), "round", "physics.cone", load_physics_config),
        (("physics", "condim"), 5, "physics.condim", load_physics_config),
        (("joint_controller", "kp"), [1.0] * 6, "joint_controller.kp", load_joint_controller_config),
        (("joint_controller", "kd"), [-1.0] * 7, "joint_controller.kd[0]", load_joint_controller_config),
        (("simulator", "control_period"), -0.02, "simulator.control_period", load_simulator_config),
    ]
    for (sec, key), value, field, loader in cases:
        data = yaml.safe_load(yaml.safe_dump(base))
        data[sec][key] = value
        p = tmp_path / "sim.yaml"
        p.write_text(yaml.safe_dump(data))
        with pytest.raises(ConfigError) as info:
            loader(p)
        assert info.value.field == field and info.value.path == p, f"{sec}.{key}={value}: {info.value}"
    data = yaml.safe_load(yaml.safe_dump(base))
    data["simulator"]["control_period"] = 0.0205
    p = tmp_path / "sim.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as info:
        Simulator(config=load_simulator_config(p))
    assert info.value.field == "simulator.control_period", f"{info.value}"
