"""The lockstep simulator: determinism, reset, input validation, following an executor, joint tracking, ground truth."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml

from cvmpc_ros.errors import ConfigError, InputError, NotFoundError
from cvmpc_ros.objects import ObjectSpec
from cvmpc_ros.paths import config_dir
from cvmpc_ros.robot.model import PandaModel
from sim_bridge.bench import bench_physics, executor, fast_trajectory, tracking_report
from sim_bridge.joint_controller import load_joint_controller_config
from sim_bridge.scene import load_physics_config
from sim_bridge.simulator import Simulator, StepResult, load_simulator_config
from sim_bridge.tracking import load_tracking_config

#: [rad] bounds on the joint tracking error (computed torque) over the fast 5 s trajectory (0.8 x
#: velocity and acceleration limits, through the JTC executor), measured at the end of every
#: control period against the analytic motion.
MAX_TRACKING_ERROR = 1e-3
RMS_TRACKING_ERROR = 2e-4


class Motion:
    """A stand-in trajectory executor: the analytic motion ``f(t) -> (q, dq, ddq)``, whatever is measured."""

    def __init__(self, f: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]):
        self.f = f
        self.times: list[float] = []

    def update(self, t: float, q_meas: np.ndarray, dq_meas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self.times.append(t)
        return self.f(t)


@pytest.fixture(scope="module")
def sim() -> Simulator:
    return Simulator("cube")


def gentle(sim: Simulator, seed: int) -> Motion:
    """A smooth random joint motion from the current state (at rest; the object stays on the tray)."""
    r = np.random.default_rng(seed)
    q0, t0 = sim.result().q.copy(), sim.time
    amp, w = r.uniform(0.05, 0.1, 7) * r.choice([-1.0, 1.0], 7), r.uniform(1.0, 2.0, 7)

    def f(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # from rest, ddq = amp w^2 sin(w t)
        wt = w * (t - t0)
        return q0 + amp * (wt - np.sin(wt)), amp * w * (1.0 - np.cos(wt)), amp * w * w * np.sin(wt)

    return Motion(f)


def _same(a: StepResult, b: StepResult) -> bool:
    return bool(a.time == b.time and np.array_equal(a.q, b.q) and np.array_equal(a.dq, b.dq)
                and np.array_equal(a.object_pos, b.object_pos) and np.array_equal(a.object_quat, b.object_quat))


def test_deterministic_for_a_seed(sim: Simulator) -> None:
    sim.reset(seed=7)
    ex = gentle(sim, seed=3)
    first = [sim.follow(ex, sim.substeps) for _ in range(40)]
    other = Simulator("cube")
    other.reset(seed=7)
    ex = gentle(other, seed=3)
    second = [other.follow(ex, other.substeps) for _ in range(40)]
    bad = [k for k, (a, b) in enumerate(zip(first, second, strict=True)) if not _same(a, b)]
    assert not bad, f"trajectories differ at periods {bad[:5]} (max q diff "\
        f"{max(np.abs(first[k].q - second[k].q).max() for k in bad):.3e} rad)"
    assert first[-1].slip < 1e-3 and not first[-1].fallen, f"gentle motion slipped {first[-1].slip} m"


def test_follow_asks_the_executor_at_every_physics_step(sim: Simulator) -> None:
    r0 = sim.reset()
    ex = gentle(sim, seed=1)
    r = sim.follow(ex, 25)
    h = sim.physics.timestep
    assert np.allclose(ex.times, h * np.arange(25), rtol=0, atol=1e-12), f"update times {ex.times[:4]}..."
    assert r.time == pytest.approx(25 * h) and not np.array_equal(r.q, r0.q)
    assert np.array_equal(r.ddq_cmd, ex.f(ex.times[-1])[2]), f"ddq_cmd {r.ddq_cmd} is not the last desired ddq"
    q, dq, ddq = ex.f(ex.times[-1])
    r2 = sim.track(q[None], dq[None], ddq[None] + 1.0)
    assert np.array_equal(r2.ddq_cmd, ddq + 1.0), "track: ddq_cmd is not the last target's acceleration"


def test_reset_puts_everything_back(sim: Simulator) -> None:
    r0 = sim.reset(seed=1)
    ex = gentle(sim, seed=5)
    run1 = [sim.follow(ex, sim.substeps) for _ in range(30)]
    assert run1[-1].time == pytest.approx(30 * 0.02), f"time {run1[-1].time}"
    moved = float(np.abs(run1[-1].q - r0.q).max())
    assert moved > 1e-2, f"the motion barely moved the arm ({moved} rad)"
    r1 = sim.reset(seed=1)
    assert _same(r0, r1) and r1.time == 0.0 and r1.slip == 0.0, f"reset state differs: {r0} vs {r1}"
    assert np.array_equal(r1.dq, np.zeros(7)), f"dq after reset {r1.dq}"
    ex = gentle(sim, seed=5)
    run2 = [sim.follow(ex, sim.substeps) for _ in range(30)]
    assert all(_same(a, b) for a, b in zip(run1, run2, strict=True)), "a rerun after reset differs"


@pytest.mark.parametrize(
    "bad",
    [
        lambda q: (q + np.nan, np.zeros(7), np.zeros(7)),
        lambda q: (q, np.full(7, np.inf), np.zeros(7)),
        lambda q: (q, np.zeros(7), np.array([0, 0, 0, -np.inf, 0, 0, 0.0])),
        lambda q: (q[:6], np.zeros(7), np.zeros(7)),
        lambda q: (q, np.zeros(7)),
        lambda q: "not a target",
    ],
)
def test_rejects_bad_targets(sim: Simulator, bad) -> None:  # type: ignore[no-untyped-def]
    r0 = sim.reset()
    with pytest.raises(InputError):
        sim.follow(Motion(lambda t: bad(r0.q)), 5)
    assert sim.time == 0.0 and np.array_equal(sim.result().q, r0.q), "a rejected target changed the state"
    try:
        arrs = [np.asarray(v, dtype=np.float64)[None] for v in bad(r0.q)]
    except (TypeError, ValueError):
        return
    if len(arrs) == 3:
        with pytest.raises(InputError):
            sim.track(*arrs)
        assert sim.time == 0.0 and np.array_equal(sim.result().q, r0.q), "a rejected target changed the state"


def test_follow_rejects_a_bad_step_count(sim: Simulator) -> None:
    r0 = sim.reset()
    hold = Motion(lambda t: (r0.q, np.zeros(7), np.zeros(7)))
    for n in (0, -1, 2.0, True):
        with pytest.raises(InputError):
            sim.follow(hold, n)  # type: ignore[arg-type]
    assert sim.time == 0.0 and not hold.times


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


@pytest.mark.parametrize("mode", ["computed_torque", "franka_pid"])
def test_hold_keeps_object(mode: str) -> None:
    sim = Simulator("cube", tracking=mode)
    r0 = sim.reset()
    ex = executor(sim)  # the JTC holding the reset pose, no trajectory
    r = sim.follow(ex, 500)
    err = float(np.abs(r.q - r0.q).max())
    assert r.slip < 1e-3 and not (r.tipped or r.fallen), f"{mode}: slip {r.slip * 1e3:.4f} mm in 0.5 s holding still"
    assert err < 1e-3, f"{mode}: holding still, joint error {err:.2e} rad"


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
    traj = fast_trajectory(sim)
    dq = np.abs(traj.velocities).max(axis=0)
    vmax = np.array(sim.panda_cfg.limits.velocity)
    assert np.all(dq > 0.75 * vmax) and np.all(dq <= vmax), f"peak |dq| {dq} vs limits {vmax}"
    ex = executor(sim, traj, allow_nonzero_end=True)
    flags = [sim.follow(ex, sim.substeps) for _ in range(len(traj.times))]
    first_bad = next((k for k, r in enumerate(flags) if r.slip > 0.02), None)
    assert first_bad is not None and flags[-1].fallen, "a near-limit trajectory must throw the cube off"
    assert flags[-1].slip > 0.02, f"slip {flags[-1].slip}"


def test_measured_acceleration_follows_command() -> None:
    """Computed torque on a light object: the measured ddq is the desired ddq of the trajectory."""
    light = Simulator(ObjectSpec("feather", "box", (0.05, 0.05, 0.05), 1e-4, 0.3))
    light.reset()
    signs = np.array([1, 1, -1, 1, -1, 1, 1.0])
    w = 4.0  # [rad/s]
    q0 = light.result().q.copy()

    def f(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # ddq = 2 sin(w t), from rest
        a = 2.0 * signs / w ** 2
        return q0 + a * (w * t - np.sin(w * t)), a * w * (1.0 - np.cos(w * t)), a * w * w * np.sin(w * t)

    ex = Motion(f)
    devs = [float(np.abs((r := light.follow(ex, light.substeps)).ddq - r.ddq_cmd).max()) for _ in range(30)]
    assert max(devs) < 0.05, f"measured ddq deviates from the desired by {max(devs):.4f} rad/s^2 (ddq up to 2)"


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
        (("tracking", "mode"), "stiff", "tracking.mode", load_tracking_config),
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
