"""A ROS-free lockstep simulator of the waiter scene.

The physics runs at 1 kHz (``physics.timestep``); at every physics step the simulated robot's
joint controller (``tracking.mode`` of ``config/sim.yaml``, :mod:`sim_bridge.tracking`: the ideal
computed-torque loop of :mod:`sim_bridge.joint_controller`, or franka_ros2's effort PID with the
robot's gravity compensation) closes the loop on a joint target (q, dq, ddq). Two ways to give it
targets:

- :meth:`Simulator.follow` asks a trajectory executor (duck-typed :class:`Executor`, e.g.
  ``sim_bridge.jtc.TrajectoryExecutor``, the emulated joint_trajectory_controller) for the target
  at every physics step, with the simulation time and the measured state of that step;
- :meth:`Simulator.track` takes explicit per-step targets.

Ground truth in every :class:`StepResult`: the object's pose in the tray frame, the slip (3-D
displacement of the object frame's origin in the tray frame since reset), its tilt relative to the
tray, and the ``tipped`` / ``fallen`` flags.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import mujoco
import numpy as np

from cvmpc_ros.errors import ConfigError, InputError
from cvmpc_ros.objects import ObjectSpec, load_object
from cvmpc_ros.paths import config_dir
from cvmpc_ros.robot.config import DEFAULT_ROBOT, NQ, RobotConfig, load_robot_config
from cvmpc_ros.yamlio import Fields, load_yaml
from sim_bridge.joint_controller import JointControllerConfig, load_joint_controller_config
from sim_bridge.scene import PhysicsConfig, Scene, build_scene, load_physics_config, object_pose_in_tray
from sim_bridge.tracking import Tracker, TrackingConfig, check_mode, load_tracking_config, make_tracker

#: [s] the robot clock at a reset of the simulator (its time 0): a JTC reads a zero stamp as "now",
#: and a controller stamps its first messages a period and a half before its tick, so the clock
#: must not start at 0 (``sim_bridge`` publishes ``/clock`` from here; the lockstep evaluation
#: reads its executor on the same clock)
CLOCK_START = 1.0


@dataclass(frozen=True)
class SimulatorConfig:
    """Section ``simulator`` of ``config/sim.yaml``."""

    control_period: float = 0.02  #: [s] the command period of the clients (a multiple of the physics timestep)
    tip_angle_deg: float = 30.0  #: [deg] object tilt relative to the tray that counts as tipped
    fall_depth: float = 0.02  #: [m] object origin this far below the tray surface counts as fallen
    source: Path | None = None  #: the YAML file it came from


def load_simulator_config(path: str | Path | None = None) -> SimulatorConfig:
    """Section ``simulator`` of ``config/sim.yaml`` (or ``path``).

    Raises:
        ConfigError: naming the field and the file.
    """
    p = Path(path) if path is not None else config_dir() / "sim.yaml"
    f = Fields(load_yaml(p), p).sub("simulator")
    d = SimulatorConfig()
    return SimulatorConfig(
        control_period=f.float("control_period", d.control_period, gt=0.0),
        tip_angle_deg=f.float("tip_angle_deg", d.tip_angle_deg, gt=0.0, le=180.0),
        fall_depth=f.float("fall_depth", d.fall_depth, gt=0.0),
        source=p,
    )


@dataclass(frozen=True)
class StepResult:
    """The state after a reset, :meth:`Simulator.follow` or :meth:`Simulator.track` (world frame =
    robot base ``panda_link0``).

    Attributes:
        time: [s] simulated time since reset.
        q, dq: (7,) [rad, rad/s] measured joint positions and velocities.
        ddq: (7,) [rad/s^2] measured joint accelerations (of the last physics step).
        ddq_cmd: (7,) [rad/s^2] the desired acceleration of the last physics step (zeros after reset).
        tau: (7,) [N m] joint torques of the last physics step.
        tray_pos: (3,) [m] tray-frame origin in the world; tray_quat: (4,) w-x-y-z world <- tray.
        object_pos: (3,) [m] object frame {B} in the tray frame; object_quat: (4,) tray <- object.
        slip: [m] displacement of {B}'s origin in the tray frame since reset.
        tilt_deg: [deg] angle between the object's z axis and the tray normal.
        tipped: tilt above the configured angle.
        fallen: the object's CoM left the tray's footprint or it dropped below the tray surface.
        saturated: (7,) bool, joints whose torque hit its limit at some step of the call.
    """

    time: float
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    ddq_cmd: np.ndarray
    tau: np.ndarray
    tray_pos: np.ndarray
    tray_quat: np.ndarray
    object_pos: np.ndarray
    object_quat: np.ndarray
    slip: float
    tilt_deg: float
    tipped: bool
    fallen: bool
    saturated: np.ndarray


def _vec(v: object, name: str, n: int = NQ) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected {n} numbers, got {v!r}") from exc
    if a.shape != (n,):
        raise InputError(f"{name}: expected shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: non-finite values {a.tolist()}")
    return a


class Executor(Protocol):
    """What :meth:`Simulator.follow` needs of a trajectory executor (``sim_bridge.jtc.TrajectoryExecutor``)."""

    def update(self, t: float, q_meas: np.ndarray,
               dq_meas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The desired (q, dq, ddq) (7,) [rad, rad/s, rad/s^2] at time ``t`` [s], given the measured state."""
        ...


class Simulator:
    """Lockstep MuJoCo simulation of the robot (Panda, FR3) carrying an object on its tray.

    Args:
        object: the object (shipped name, YAML path or ObjectSpec); :meth:`reset` may change it.
        robot: the robot profile: a RobotConfig, a name of ``config/robots/`` or a YAML path
            (default: ``panda_cfg``, else the Panda).
        panda_cfg, physics, controller, config, tracking_config: the configs (defaults from
            ``config/``; ``controller`` holds the gains of the computed-torque mode; ``panda_cfg``
            is the robot config under its old name).
        tracking: overrides ``tracking.mode``: 'computed_torque' or 'franka_pid'.

    Raises:
        ConfigError: an unknown tracking mode (listing the choices), a control period that is not
            a multiple of the physics timestep.
    """

    def __init__(self, object: str | Path | ObjectSpec = "cube", *, robot: RobotConfig | str | Path | None = None,
                 panda_cfg: RobotConfig | None = None,
                 physics: PhysicsConfig | None = None, controller: JointControllerConfig | None = None,
                 config: SimulatorConfig | None = None, tracking: str | None = None,
                 tracking_config: TrackingConfig | None = None):
        if robot is None:
            robot = panda_cfg if panda_cfg is not None else DEFAULT_ROBOT
        #: the robot profile (its old name: the Panda was the only robot)
        self.panda_cfg = robot if isinstance(robot, RobotConfig) else load_robot_config(robot)
        self.physics = physics if physics is not None else load_physics_config()
        self.controller_cfg = controller if controller is not None else load_joint_controller_config()
        self.config = config if config is not None else load_simulator_config()
        self.tracking_cfg = tracking_config if tracking_config is not None else load_tracking_config()
        self.tracking: str = (check_mode(tracking, field="tracking") if tracking is not None
                              else self.tracking_cfg.mode)  #: the joint controller's mode
        n = self.config.control_period / self.physics.timestep
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise ConfigError(
                f"control period {self.config.control_period} s is not a multiple of the physics "
                f"timestep {self.physics.timestep} s",
                path=self.config.source,
                field="simulator.control_period",
            )
        self.substeps = round(n)  #: physics steps per control period
        self._object = object if isinstance(object, ObjectSpec) else load_object(object)
        self._build(self._object)
        self.seed = 0
        self._reset_state(self.panda_cfg.home_q("center"))

    # ---------------------------------------------------------------- set-up
    def _build(self, obj: ObjectSpec) -> None:
        self.scene: Scene = build_scene(obj, self.panda_cfg, physics=self.physics)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self.controller: Tracker = self._make_controller()
        self._qa = self.scene.robot_qpos
        self._da = self.scene.robot_dof
        self._oq = self.scene.object_qpos
        jids = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n)
                for n in self.panda_cfg.joint_names]
        self._q_lo = self.model.jnt_range[jids, 0].copy()  # [rad] URDF position limits
        self._q_hi = self.model.jnt_range[jids, 1].copy()

    def _make_controller(self) -> Tracker:
        return make_tracker(self.tracking, self.model, self.scene.robot_qpos, self.scene.robot_dof,
                            computed_torque=self.controller_cfg, tracking=self.tracking_cfg,
                            torque_limit=self.panda_cfg.limits.torque, dt=self.physics.timestep)

    @property
    def object(self) -> ObjectSpec:
        """The object currently on the tray."""
        return self._object

    @property
    def time(self) -> float:
        """[s] simulated time since reset."""
        return float(self.data.time)

    def reset(self, object: str | Path | ObjectSpec | None = None,
              start: str | np.ndarray | Sequence[float] = "center", seed: int = 0) -> StepResult:
        """Put the robot at ``start`` at rest and the object at rest on the tray's centre.

        Args:
            object: a new object (name, YAML path or ObjectSpec); None keeps the current one.
            start: a home name of the robot profile ('center', 'left') or a (7,) q [rad].
            seed: recorded; the simulation is deterministic and the seed perturbs nothing, so the
                same seed and commands give identical trajectories.

        Raises:
            InputError: a start configuration of the wrong shape, non-finite or outside the joint limits.
            ConfigError / NotFoundError: an unknown start name or object.
        """
        if object is not None:
            obj = object if isinstance(object, ObjectSpec) else load_object(object)
            if obj != self._object:
                self._object = obj
                self._build(obj)
        if isinstance(start, str):
            q0 = self.panda_cfg.home_q(start)
        else:
            q0 = _vec(start, "start")
            if np.any(q0 < self._q_lo) or np.any(q0 > self._q_hi):
                raise InputError(f"start {q0.tolist()} outside the joint limits")
        self.seed = int(seed)
        return self._reset_state(q0)

    def _reset_state(self, q0: np.ndarray) -> StepResult:
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, self.scene.home_key)
        d.qpos[self._qa] = q0
        mujoco.mj_kinematics(m, d)
        tb = self.scene.tray_body
        d.qpos[self._oq:self._oq + 3] = d.xpos[tb]
        d.qpos[self._oq + 3:self._oq + 7] = d.xquat[tb]
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        self.controller = self._make_controller()  # no state (PID integral) carried over
        self._ddq_cmd = np.zeros(NQ)
        self._tau = np.zeros(NQ)
        self._saturated = np.zeros(NQ, dtype=bool)
        self._p0, _ = object_pose_in_tray(m, d, self.scene)
        return self.result()

    # ---------------------------------------------------------------- stepping
    def follow(self, executor: Executor, n: int) -> StepResult:
        """Advance ``n`` physics steps tracking the targets of a trajectory executor.

        At each physics step (after ``mj_step1``), ``executor.update(t, q, dq)`` is called with the
        simulation time of that step's start [s] and the measured joint state; the joint controller
        tracks the (q, dq, ddq) it returns during the step (the robot side of a JTC at 1 kHz).

        Args:
            executor: anything with ``update(t, q_meas, dq_meas) -> (q, dq, ddq)`` (:class:`Executor`).
            n: the number of physics steps, >= 1.

        Raises:
            InputError: n < 1, or a target of the wrong shape or non-finite (the physics step of that
                target is not taken; the steps before it stand).
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise InputError(f"n: expected an integer >= 1, got {n!r}")
        m, d, ctrl = self.model, self.data, self.controller
        qa, da = self._qa, self._da
        sat = np.zeros(NQ, dtype=bool)
        tau, ddq = self._tau, self._ddq_cmd
        try:
            for _ in range(int(n)):
                mujoco.mj_step1(m, d)
                target = executor.update(float(d.time), d.qpos[qa].copy(), d.qvel[da].copy())
                try:
                    q_raw, dq_raw, ddq_raw = target
                except (TypeError, ValueError) as exc:
                    raise InputError(f"executor target: expected (q, dq, ddq), got {target!r}") from exc
                q_t = _vec(q_raw, "executor q")
                dq_t = _vec(dq_raw, "executor dq")
                ddq_t = _vec(ddq_raw, "executor ddq")
                tau = ctrl.torque(d, q_t, dq_t, ddq_t)
                sat |= ctrl.saturated
                d.ctrl[:NQ] = tau
                mujoco.mj_step2(m, d)
                ddq = ddq_t
        finally:
            self._tau, self._ddq_cmd, self._saturated = tau, ddq.copy(), sat
        return self.result()

    def track(self, q_tgt: np.ndarray, dq_tgt: np.ndarray, ddq_tgt: np.ndarray) -> StepResult:
        """Advance ``len(q_tgt)`` physics steps following explicit per-step joint targets.

        Row k is the target at the *start* of physics step k, with its acceleration as feed-forward.

        Args:
            q_tgt, dq_tgt, ddq_tgt: (n, 7) [rad, rad/s, rad/s^2], n >= 1, finite.

        Raises:
            InputError: wrong shapes or non-finite values (nothing is simulated then).
        """
        arrs = []
        for name, v in (("q_tgt", q_tgt), ("dq_tgt", dq_tgt), ("ddq_tgt", ddq_tgt)):
            a = np.asarray(v, dtype=np.float64)
            if a.ndim != 2 or a.shape[1] != NQ or a.shape[0] < 1:
                raise InputError(f"{name}: expected shape (n, {NQ}) with n >= 1, got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise InputError(f"{name}: non-finite values")
            arrs.append(a)
        if not arrs[0].shape == arrs[1].shape == arrs[2].shape:
            raise InputError(f"targets of different lengths: {[a.shape[0] for a in arrs]}")
        return self._track(*arrs)

    def _track(self, q_tgt: np.ndarray, dq_tgt: np.ndarray, ddq_tgt: np.ndarray) -> StepResult:
        m, d, ctrl = self.model, self.data, self.controller
        sat = np.zeros(NQ, dtype=bool)
        tau = self._tau
        for k in range(q_tgt.shape[0]):
            mujoco.mj_step1(m, d)
            tau = ctrl.torque(d, q_tgt[k], dq_tgt[k], ddq_tgt[k])
            sat |= ctrl.saturated
            d.ctrl[:NQ] = tau
            mujoco.mj_step2(m, d)
        self._tau = tau
        self._saturated = sat
        self._ddq_cmd = ddq_tgt[-1].copy()
        return self.result()

    # ---------------------------------------------------------------- ground truth
    def result(self) -> StepResult:
        """The current state as a :class:`StepResult` (kinematics of ``data`` must be current)."""
        m, d, sc = self.model, self.data, self.scene
        p, quat = object_pose_in_tray(m, d, sc)
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, quat)
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(r[8])))))
        # CoM of the object in the tray frame
        rt = d.xmat[sc.tray_body].reshape(3, 3)
        com = rt.T @ (d.xipos[sc.object_body] - d.xpos[sc.tray_body])
        hx, hy = sc.panda.tray.size[0] / 2.0, sc.panda.tray.size[1] / 2.0
        fallen = bool(abs(com[0]) > hx or abs(com[1]) > hy or p[2] < -self.config.fall_depth)
        return StepResult(
            time=float(d.time),
            q=d.qpos[self._qa].copy(),
            dq=d.qvel[self._da].copy(),
            ddq=d.qacc[self._da].copy(),
            ddq_cmd=self._ddq_cmd.copy(),
            tau=self._tau.copy(),
            tray_pos=d.xpos[sc.tray_body].copy(),
            tray_quat=d.xquat[sc.tray_body].copy(),
            object_pos=p,
            object_quat=quat,
            slip=float(np.linalg.norm(p - self._p0)),
            tilt_deg=tilt,
            tipped=tilt > self.config.tip_angle_deg,
            fallen=fallen,
            saturated=self._saturated.copy(),
        )
