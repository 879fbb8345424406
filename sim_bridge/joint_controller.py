"""The Franka's 1 kHz joint controller, emulated in MuJoCo.

Per physics step the controller reads the measured (q, dq), and with MuJoCo's own joint-space
mass matrix M(q), bias forces c(q, dq) (Coriolis, centrifugal, gravity) and passive forces
(joint damping) computes the computed-torque law

    tau = M (ddq_des + kp (q_des - q) + kd (dq_des - dq)) + c - f_passive,

i.e. inverse-dynamics feed-forward of the target acceleration plus a PD loop whose gains are in
acceleration units (so one pair of gains gives the same closed-loop bandwidth on every joint),
clipped to the torque limits of the robot profile (``config/robots/``). The object on the tray is not part of the
controller's model: its contact force is a disturbance the PD loop rejects, as on the real robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from cvmpc_ros.errors import ConfigError
from cvmpc_ros.paths import config_dir
from cvmpc_ros.robot.config import NQ
from cvmpc_ros.yamlio import Fields, load_yaml


@dataclass(frozen=True)
class JointControllerConfig:
    """Gains of the emulated joint controller (section ``joint_controller`` of ``config/sim.yaml``)."""

    kp: tuple[float, ...]  #: [1/s^2] position gain per joint (closed loop omega_n = sqrt(kp))
    kd: tuple[float, ...]  #: [1/s] velocity gain per joint (critical damping: kd = 2 sqrt(kp))
    source: Path | None = None  #: the YAML file it came from


def load_joint_controller_config(path: str | Path | None = None) -> JointControllerConfig:
    """Section ``joint_controller`` of ``config/sim.yaml`` (or ``path``).

    Raises:
        ConfigError: naming the field and the file (wrong length, non-positive gain, ...).
    """
    p = Path(path) if path is not None else config_dir() / "sim.yaml"
    f = Fields(load_yaml(p), p).sub("joint_controller")
    kp = f.floats("kp", length=NQ, gt=0.0)
    kd = f.floats("kd", length=NQ, gt=0.0)
    return JointControllerConfig(kp=kp, kd=kd, source=p)


class JointController:
    """Computed-torque joint controller for the dofs ``dof`` of a MuJoCo model.

    Args:
        model: the compiled scene.
        qpos_adr: (n,) qpos addresses of the controlled (hinge or slide) joints.
        dof: (n,) dof addresses of the same joints.
        config: the gains, n entries each.
        torque_limit: (n,) [N m] symmetric torque limits.
    """

    def __init__(self, model: mujoco.MjModel, qpos_adr: np.ndarray, dof: np.ndarray,
                 config: JointControllerConfig,
                 torque_limit: np.ndarray | tuple[float, ...]):
        self.model = model
        self.qpos_adr = np.asarray(qpos_adr, dtype=np.int64)
        self.dof = np.asarray(dof, dtype=np.int64)
        n = len(self.dof)
        if len(config.kp) != n or len(config.kd) != n:
            raise ConfigError(f"expected {n} gains", path=config.source, field="joint_controller.kp")
        self.config = config
        self.kp = np.array(config.kp, dtype=np.float64)
        self.kd = np.array(config.kd, dtype=np.float64)
        self.torque_limit = np.asarray(torque_limit, dtype=np.float64)
        self._acc = np.zeros(model.nv)
        self._mv = np.zeros(model.nv)
        self.saturated = np.zeros(n, dtype=bool)  #: joints whose last torque hit the limit

    def torque(self, data: mujoco.MjData, q_des: np.ndarray, dq_des: np.ndarray,
               ddq_des: np.ndarray) -> np.ndarray:
        """(n,) [N m] torque for the current state of ``data``.

        ``data`` must have its position- and velocity-dependent quantities current (qM,
        qfrc_bias, qfrc_passive), as after ``mj_step1`` or ``mj_forward``.

        Args:
            q_des, dq_des, ddq_des: (n,) targets [rad, rad/s, rad/s^2].
        """
        dof = self.dof
        q = data.qpos[self.qpos_adr]
        dq = data.qvel[dof]
        acc = ddq_des + self.kp * (q_des - q) + self.kd * (dq_des - dq)
        self._acc[:] = 0.0
        self._acc[dof] = acc
        mujoco.mj_mulM(self.model, data, self._mv, self._acc)
        tau = self._mv[dof] + data.qfrc_bias[dof] - data.qfrc_passive[dof]
        lim = self.torque_limit
        self.saturated = np.abs(tau) > lim
        return np.clip(tau, -lim, lim)
