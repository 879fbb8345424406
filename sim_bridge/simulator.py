"""A ROS-free lockstep simulator of the waiter scene.

One :meth:`Simulator.step` takes one command ``(q_des, dq_des, ddq_des)`` — the target at the end
of one control period (default 0.02 s) and the joint acceleration held during it — and advances
the physics by one period at 1 kHz, with the emulated Franka joint controller
(:mod:`sim_bridge.joint_controller`) closing the loop at every physics step.

Target interpolation inside a period (n = period / timestep physics steps of length h): starting
from the previous target (q_0, dq_0), the acceleration ``ddq_des`` is held and integrated at 1 kHz
by semi-implicit Euler, ``dq_j = dq_0 + j h ddq``, ``q_j = q_{j-1} + h dq_j`` — exactly how MuJoCo
integrates the robot, so a perfectly tracked period ends at (q_n, dq_n). A command integrated at the
coarse period by the same scheme differs from (q_n, dq_n) by O(h T ddq); that difference is spread
linearly over the period, ``target_j = (q_j, dq_j) + (j / n) ((q_des, dq_des) - (q_n, dq_n))``, so
the target lands exactly on the command at the period's end and never drifts.

A client that integrates its accelerations by semi-implicit Euler at the coarse period
(``q' = q + T (dq + T ddq)``) sends positions that lead the 1 kHz integration by ``T (T - h) / 2 ddq``
per period (about half a period times the velocity); the linear spreading then shows up as an
acceleration deviation of roughly ``(T - h) / 2`` times the commanded jerk. :func:`consistent_command`
gives the command that the 1 kHz integration reproduces exactly (no deviation at all).

Ground truth in every :class:`StepResult`: the object's pose in the tray frame, the slip (3-D
displacement of the object frame's origin in the tray frame since reset), its tilt relative to the
tray, and the ``tipped`` / ``fallen`` flags.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from cvmpc_ros.errors import ConfigError, InputError
from cvmpc_ros.objects import ObjectSpec, load_object
from cvmpc_ros.paths import config_dir
from cvmpc_ros.robot.config import NQ, PandaConfig, load_panda_config
from cvmpc_ros.yamlio import Fields, load_yaml
from sim_bridge.joint_controller import JointController, JointControllerConfig, load_joint_controller_config
from sim_bridge.scene import PhysicsConfig, Scene, build_scene, load_physics_config, object_pose_in_tray


@dataclass(frozen=True)
class SimulatorConfig:
    """Section ``simulator`` of ``config/sim.yaml``."""

    control_period: float = 0.02  #: [s] length of one command (a multiple of the physics timestep)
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
    """The state after a reset or one control period (world frame = robot base ``panda_link0``).

    Attributes:
        time: [s] simulated time since reset.
        q, dq: (7,) [rad, rad/s] measured joint positions and velocities.
        ddq: (7,) [rad/s^2] measured joint accelerations (of the last physics step).
        ddq_cmd: (7,) [rad/s^2] the commanded acceleration of the period (zeros after reset).
        tau: (7,) [N m] joint torques of the last physics step.
        tray_pos: (3,) [m] tray-frame origin in the world; tray_quat: (4,) w-x-y-z world <- tray.
        object_pos: (3,) [m] object frame {B} in the tray frame; object_quat: (4,) tray <- object.
        slip: [m] displacement of {B}'s origin in the tray frame since reset.
        tilt_deg: [deg] angle between the object's z axis and the tray normal.
        tipped: tilt above the configured angle.
        fallen: the object's CoM left the tray's footprint or it dropped below the tray surface.
        saturated: (7,) bool, joints whose torque hit its limit at some step of the period.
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


Command = tuple[np.ndarray, np.ndarray, np.ndarray] | Sequence[Sequence[float]] | np.ndarray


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


def consistent_command(q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, period: float = 0.02,
                       timestep: float = 0.001) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The command reached by holding ``ddq`` for one period from (q, dq), integrated at 1 kHz.

    Semi-implicit Euler over n = period / timestep steps of h: ``dq' = dq + T ddq`` and
    ``q' = q + T dq + ddq T (T + h) / 2``. A stream of such commands is tracked with no
    interpolation correction (see the module docstring).

    Args:
        q, dq, ddq: (7,) [rad, rad/s, rad/s^2] the target at the start of the period and the
            acceleration held during it.

    Returns:
        (q_des, dq_des, ddq) at the end of the period.
    """
    T, h = period, timestep
    q, dq, ddq = (np.asarray(v, dtype=np.float64) for v in (q, dq, ddq))
    return q + T * dq + ddq * (T * (T + h) / 2.0), dq + T * ddq, ddq.copy()


class Simulator:
    """Lockstep MuJoCo simulation of the Panda carrying an object on its tray.

    Args:
        object: the object (shipped name, YAML path or ObjectSpec); :meth:`reset` may change it.
        panda_cfg, physics, controller, config: the configs (defaults from ``config/``).

    Call :meth:`reset` before the first :meth:`step`.
    """

    def __init__(self, object: str | Path | ObjectSpec = "cube", *, panda_cfg: PandaConfig | None = None,
                 physics: PhysicsConfig | None = None, controller: JointControllerConfig | None = None,
                 config: SimulatorConfig | None = None):
        self.panda_cfg = panda_cfg if panda_cfg is not None else load_panda_config()
        self.physics = physics if physics is not None else load_physics_config()
        self.controller_cfg = controller if controller is not None else load_joint_controller_config()
        self.config = config if config is not None else load_simulator_config()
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
        self.controller = JointController(self.model, self.scene.robot_qpos, self.scene.robot_dof,
                                          self.controller_cfg, self.panda_cfg.limits.torque)
        self._qa = self.scene.robot_qpos
        self._da = self.scene.robot_dof
        self._oq = self.scene.object_qpos
        jids = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n)
                for n in self.panda_cfg.joint_names]
        self._q_lo = self.model.jnt_range[jids, 0].copy()  # [rad] URDF position limits
        self._q_hi = self.model.jnt_range[jids, 1].copy()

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
            start: a home name of ``config/panda.yaml`` ('center', 'left') or a (7,) q [rad].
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
        self._q_t = q0.copy()  # the current target (q, dq)
        self._dq_t = np.zeros(NQ)
        self._ddq_cmd = np.zeros(NQ)
        self._tau = np.zeros(NQ)
        self._saturated = np.zeros(NQ, dtype=bool)
        self._p0, _ = object_pose_in_tray(m, d, self.scene)
        return self.result()

    # ---------------------------------------------------------------- stepping
    def step(self, command: Command) -> StepResult:
        """Advance one control period tracking ``command = (q_des, dq_des, ddq_des)``.

        Args:
            command: three (7,) arrays [rad, rad/s, rad/s^2] (or a (3, 7) array): the target at
                the end of the period and the acceleration held during it.

        Raises:
            InputError: wrong shape or non-finite values (nothing is simulated then).
        """
        try:
            q_des_raw, dq_des_raw, ddq_raw = command
        except (TypeError, ValueError) as exc:
            raise InputError(f"command: expected (q_des, dq_des, ddq_des), got {command!r}") from exc
        q_des = _vec(q_des_raw, "q_des")
        dq_des = _vec(dq_des_raw, "dq_des")
        ddq = _vec(ddq_raw, "ddq_des")

        n, h = self.substeps, self.physics.timestep
        j = np.arange(n + 1, dtype=np.float64)[:, None]  # target at the start of each substep, and the end
        dq_int = self._dq_t + ddq * (j * h)
        q_int = self._q_t + h * np.cumsum(np.vstack([np.zeros((1, NQ)), dq_int[1:]]), axis=0)
        frac = j / n
        q_tgt = q_int + frac * (q_des - q_int[-1])
        dq_tgt = dq_int + frac * (dq_des - dq_int[-1])
        res = self._track(q_tgt[:n], dq_tgt[:n], np.broadcast_to(ddq, (n, NQ)))
        self._q_t, self._dq_t, self._ddq_cmd = q_des, dq_des, ddq
        return res

    def track(self, q_tgt: np.ndarray, dq_tgt: np.ndarray, ddq_tgt: np.ndarray) -> StepResult:
        """Advance ``len(q_tgt)`` physics steps following explicit per-step joint targets.

        The interface of an online interpolator (``sim_bridge``'s ruckig stream): row k is the
        target at the *start* of physics step k, with its acceleration as feed-forward.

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
        res = self._track(*arrs)
        self._q_t, self._dq_t, self._ddq_cmd = arrs[0][-1].copy(), arrs[1][-1].copy(), arrs[2][-1].copy()
        return res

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
