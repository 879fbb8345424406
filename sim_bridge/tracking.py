"""The simulated robot's 1 kHz joint tracking loop, selectable by ``tracking.mode`` in ``config/sim.yaml``.

Two controllers behind one interface (:class:`Tracker`: ``torque(data, q_des, dq_des, ddq_des)``
and ``.saturated``):

- ``computed_torque`` (default): :class:`sim_bridge.joint_controller.JointController`, inverse
  dynamics feed-forward plus a PD loop in acceleration units (an ideal, very stiff robot).
- ``franka_pid``: franka_ros2's ``fr3_arm_controller``, a stock joint_trajectory_controller with
  the ``effort`` command interface, ``tau = PID(q_des - q, dq_des - dq)`` per joint (ros2_control's
  control_toolbox PID, ``ff_velocity_scale`` 0, no acceleration feed-forward), plus the gravity
  compensation that libfranka's torque interface adds on the robot: the gravity torque of the
  robot's own bodies, the tray included (it is the configured end-effector payload). The object
  on the tray is not compensated — its weight and contact forces are a disturbance, as on the
  real arm. The sum is clipped to the torque limits of the robot profile (``config/robots/``).

The gravity torque is MuJoCo's recursive Newton-Euler (``mj_rne``, no acceleration term) run
with the joint velocities *and* the body velocities ``data.cvel`` zeroed (``mj_rne`` reads both),
then restored: exactly ``qfrc_bias`` at zero velocity. The object is a free body, not part of the
arm's kinematic tree, so it does not enter the arm's rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import mujoco
import numpy as np

from cvmpc_ros.errors import ConfigError
from cvmpc_ros.paths import config_dir
from cvmpc_ros.robot.config import NQ
from cvmpc_ros.yamlio import Fields, check_float, load_yaml
from sim_bridge.joint_controller import JointController, JointControllerConfig

#: the tracking modes, ``tracking.mode`` of ``config/sim.yaml``
TRACKING_MODES = ("computed_torque", "franka_pid")


class Tracker(Protocol):
    """A joint controller closing the loop at every physics step."""

    saturated: np.ndarray  #: (n,) bool: joints whose last torque hit the limit

    def torque(self, data: mujoco.MjData, q_des: np.ndarray, dq_des: np.ndarray,
               ddq_des: np.ndarray) -> np.ndarray:
        """(n,) [N m] torque for the current state of ``data`` (as after ``mj_step1``)."""
        ...


@dataclass(frozen=True)
class FrankaPidConfig:
    """Gains of the ``franka_pid`` mode (``tracking.franka_pid``; franka_bringup defaults)."""

    p: tuple[float, ...] = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)  #: [N m/rad] per joint
    d: tuple[float, ...] = (30.0, 30.0, 30.0, 30.0, 10.0, 10.0, 5.0)  #: [N m s/rad] per joint
    i: tuple[float, ...] = (0.0,) * NQ  #: [N m/(rad s)] per joint
    i_clamp: tuple[float, ...] = (1.0,) * NQ  #: [N m] bound on |i term| per joint
    gravity_compensation: bool = True  #: the robot adds its own gravity torque (libfranka)


@dataclass(frozen=True)
class TrackingConfig:
    """Section ``tracking`` of ``config/sim.yaml``."""

    mode: str = "computed_torque"  #: one of :data:`TRACKING_MODES`
    franka_pid: FrankaPidConfig = FrankaPidConfig()  #: gains of mode ``franka_pid``
    source: Path | None = None  #: the YAML file it came from


def _gains(f: Fields, key: str, default: tuple[float, ...], *, gt: float | None = None,
           ge: float | None = None) -> tuple[float, ...]:
    v = f.raw(key, list(default))
    if isinstance(v, (str, bytes)) or not isinstance(v, (list, tuple)):
        raise ConfigError(f"expected a list of {NQ} numbers, got {v!r}", path=f.path, field=f._name(key))
    if len(v) != NQ:
        raise ConfigError(f"expected {NQ} numbers, got {len(v)}", path=f.path, field=f._name(key))
    return tuple(check_float(x, f"{f._name(key)}[{j}]", f.path, gt=gt, ge=ge) for j, x in enumerate(v))


def check_mode(mode: str, path: str | Path | None = None, field: str = "tracking.mode") -> str:
    """``mode`` if it is one of :data:`TRACKING_MODES`, else a ConfigError listing them."""
    if mode not in TRACKING_MODES:
        raise ConfigError(f"unknown tracking mode {mode!r}; choices: {', '.join(TRACKING_MODES)}",
                          path=path, field=field)
    return mode


def load_tracking_config(path: str | Path | None = None) -> TrackingConfig:
    """Section ``tracking`` of ``config/sim.yaml`` (or ``path``); absent: the defaults.

    Raises:
        ConfigError: naming the field and the file (unknown mode, wrong length, negative gain, ...).
    """
    p = Path(path) if path is not None else config_dir() / "sim.yaml"
    f = Fields(load_yaml(p), p).sub("tracking", {})
    d = TrackingConfig()
    mode = check_mode(f.str("mode", d.mode), p)
    g = f.sub("franka_pid", {})
    dg = FrankaPidConfig()
    pid = FrankaPidConfig(
        p=_gains(g, "p", dg.p, gt=0.0),
        d=_gains(g, "d", dg.d, ge=0.0),
        i=_gains(g, "i", dg.i, ge=0.0),
        i_clamp=_gains(g, "i_clamp", dg.i_clamp, ge=0.0),
        gravity_compensation=g.bool("gravity_compensation", dg.gravity_compensation),
    )
    return TrackingConfig(mode=mode, franka_pid=pid, source=p)


class GravityTorque:
    """The gravity torque of the arm's dofs, ``qfrc_bias`` at zero velocity, from ``mj_rne``.

    Args:
        model: the compiled scene.
        dof: (n,) dof addresses of the arm joints.
    """

    def __init__(self, model: mujoco.MjModel, dof: np.ndarray):
        self.model = model
        self.dof = np.asarray(dof, dtype=np.int64)
        self._out = np.zeros(model.nv)
        self._qvel = np.zeros(model.nv)
        self._cvel = np.zeros((model.nbody, 6))

    def __call__(self, data: mujoco.MjData) -> np.ndarray:
        """(n,) [N m] for the positions of ``data`` (``cinert``/``cdof`` current, as after ``mj_step1``).

        ``data`` is left unchanged (``qvel`` and ``cvel`` are zeroed for the call and restored).
        """
        self._qvel[:] = data.qvel
        self._cvel[:] = data.cvel
        data.qvel[:] = 0.0
        data.cvel[:] = 0.0
        try:
            mujoco.mj_rne(self.model, data, 0, self._out)
        finally:
            data.qvel[:] = self._qvel
            data.cvel[:] = self._cvel
        return self._out[self.dof].copy()


class FrankaPid:
    """franka_ros2's ``fr3_arm_controller`` (JTC, effort interface) plus the robot's gravity compensation.

    Per joint, control_toolbox's PID on the JTC's state error (``antiwindup`` false: the i term,
    ``i * integral(e dt)``, is clamped to ``[-i_clamp, i_clamp]``)::

        tau = p e + clamp(i sum(e dt), -i_clamp, i_clamp) + d de + g(q),   e = q_des - q, de = dq_des - dq

    clipped to the torque limits. ``ddq_des`` is not used (JTC has no acceleration feed-forward).

    Args:
        model: the compiled scene.
        qpos_adr, dof: (n,) qpos / dof addresses of the arm joints.
        config: the gains.
        torque_limit: (n,) [N m] symmetric torque limits.
        dt: [s] the update period (the physics timestep).
    """

    def __init__(self, model: mujoco.MjModel, qpos_adr: np.ndarray, dof: np.ndarray,
                 config: FrankaPidConfig, torque_limit: np.ndarray | tuple[float, ...], dt: float):
        self.qpos_adr = np.asarray(qpos_adr, dtype=np.int64)
        self.dof = np.asarray(dof, dtype=np.int64)
        n = len(self.dof)
        self.config = config
        self.p = np.array(config.p, dtype=np.float64)
        self.d = np.array(config.d, dtype=np.float64)
        self.i = np.array(config.i, dtype=np.float64)
        self.i_clamp = np.array(config.i_clamp, dtype=np.float64)
        if not (len(self.p) == len(self.d) == len(self.i) == len(self.i_clamp) == n):
            raise ConfigError(f"expected {n} gains", field="tracking.franka_pid.p")
        self.dt = float(dt)
        self.torque_limit = np.asarray(torque_limit, dtype=np.float64)
        self.gravity = GravityTorque(model, self.dof) if config.gravity_compensation else None
        self.integral = np.zeros(n)  #: [rad s] integrated position error
        self.saturated = np.zeros(n, dtype=bool)

    def reset(self) -> None:
        """Forget the integrated error."""
        self.integral[:] = 0.0
        self.saturated = np.zeros(len(self.dof), dtype=bool)

    def torque(self, data: mujoco.MjData, q_des: np.ndarray, dq_des: np.ndarray,
               ddq_des: np.ndarray) -> np.ndarray:
        """(n,) [N m] for the current state of ``data`` (kinematics current, as after ``mj_step1``)."""
        e = q_des - data.qpos[self.qpos_adr]
        de = dq_des - data.qvel[self.dof]
        self.integral += self.dt * e
        tau = self.p * e + np.clip(self.i * self.integral, -self.i_clamp, self.i_clamp) + self.d * de
        if self.gravity is not None:
            tau = tau + self.gravity(data)
        lim = self.torque_limit
        self.saturated = np.abs(tau) > lim
        return np.clip(tau, -lim, lim)


def make_tracker(mode: str, model: mujoco.MjModel, qpos_adr: np.ndarray, dof: np.ndarray, *,
                 computed_torque: JointControllerConfig, tracking: TrackingConfig,
                 torque_limit: np.ndarray | tuple[float, ...], dt: float) -> Tracker:
    """The joint controller of ``mode`` (one of :data:`TRACKING_MODES`).

    Raises:
        ConfigError: an unknown mode, listing the choices.
    """
    check_mode(mode, tracking.source)
    if mode == "franka_pid":
        return FrankaPid(model, qpos_adr, dof, tracking.franka_pid, torque_limit, dt)
    return JointController(model, qpos_adr, dof, computed_torque, torque_limit)
