"""The Pinocchio model of a robot profile (Panda, FR3) with locked fingers and the tray frame.

This is the single source of the robot's geometry: the batched torch kinematics
(:mod:`cvmpc_ros.robot.kinematics`) are derived from it, and the MuJoCo scene compiles the
same URDF text (:meth:`RobotConfig.urdf_text`: the profile's file, renamed to the arm prefix and
with the hand added where the file lacks it, or a running robot's ``robot_description``).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from cvmpc_ros.errors import ConfigError
from cvmpc_ros.robot.config import DEFAULT_ROBOT, RobotConfig, load_robot_config

TRAY_FRAME = "tray"


@dataclass(frozen=True)
class RobotModel:
    """A reduced (7-DoF) Pinocchio model with a ``tray`` frame.

    Attributes:
        model: pinocchio.Model with nq = nv = 7 (fingers locked); its position limits are the
            profile's datasheet range where the profile gives one (FR3), else the URDF's.
        tray_frame_id: index of the tray frame in ``model.frames``.
        config: the RobotConfig it was built from.
    """

    model: pin.Model
    tray_frame_id: int
    config: RobotConfig
    #: per-thread pin.Data of :meth:`tray_states` and :meth:`tray_pose_jacobian` (not copied, not pickled, not compared)
    _scratch: threading.local = field(default_factory=threading.local, init=False, repr=False, compare=False)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop("_scratch", None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        object.__setattr__(self, "_scratch", threading.local())

    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def q_lower(self) -> np.ndarray:
        """(nq,) [rad] lower position limits (datasheet where the profile gives them, else the URDF's)."""
        return np.array(self.model.lowerPositionLimit, dtype=np.float64)

    @property
    def q_upper(self) -> np.ndarray:
        """(nq,) [rad] upper position limits (datasheet where the profile gives them, else the URDF's)."""
        return np.array(self.model.upperPositionLimit, dtype=np.float64)

    def tray_state(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> dict[str, np.ndarray]:
        """Reference tray state of one configuration, by Pinocchio (world-aligned, at the tray origin).

        Returns a dict with p (3,) [m], R (3, 3), v (3,) [m/s], w (3,) [rad/s], a (3,) classical
        linear acceleration [m/s^2], alpha (3,) [rad/s^2], J (6, nq) [linear; angular].
        """
        data = self.model.createData()
        pin.forwardKinematics(self.model, data, q, dq, ddq)
        pin.updateFramePlacements(self.model, data)
        fid = self.tray_frame_id
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        vel = pin.getFrameVelocity(self.model, data, fid, frame)
        acc = pin.getFrameClassicalAcceleration(self.model, data, fid, frame)
        jac = pin.computeFrameJacobian(self.model, data, q, fid, frame)
        oMf = data.oMf[fid]
        return {
            "p": np.array(oMf.translation),
            "R": np.array(oMf.rotation),
            "v": np.array(vel.linear),
            "w": np.array(vel.angular),
            "a": np.array(acc.linear),
            "alpha": np.array(acc.angular),
            "J": np.array(jac),
        }

    def _data(self) -> Any:
        """This thread's pin.Data of the model (created on its first use, then reused)."""
        data = getattr(self._scratch, "data", None)
        if data is None:
            data = self._scratch.data = self.model.createData()
        return data

    def tray_pose_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tray pose and Jacobian of one configuration q (nq,): p (3,) [m], R (3, 3), J (6, nq)
        [linear; angular], world-aligned; a per-thread pin.Data reused (a few microseconds a call)."""
        data = self._data()
        q = np.ascontiguousarray(q, dtype=np.float64)
        pin.forwardKinematics(self.model, data, q)
        oMf = pin.updateFramePlacement(self.model, data, self.tray_frame_id)
        jac = pin.computeFrameJacobian(self.model, data, q, self.tray_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return np.array(oMf.translation), np.array(oMf.rotation), np.array(jac)

    def tray_states(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> dict[str, np.ndarray]:
        """Reference tray states of a few configurations (M, nq) each, by Pinocchio: the fields of
        :meth:`tray_state` but J, stacked: p (M, 3), R (M, 3, 3), v, w, a, alpha (M, 3).

        For a handful of states (the braking tail's): no Jacobian, one pin.Data reused (one per
        thread, so concurrent calls from several threads are safe).
        """
        q, dq, ddq = (np.ascontiguousarray(x, dtype=np.float64) for x in (q, dq, ddq))
        m = len(q)
        p, v, w, a, alpha = (np.empty((m, 3)) for _ in range(5))
        R = np.empty((m, 3, 3))
        data = self._data()
        model, fid = self.model, self.tray_frame_id
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for i in range(m):
            pin.forwardKinematics(model, data, q[i], dq[i], ddq[i])
            oMf = pin.updateFramePlacement(model, data, fid)
            vel = pin.getFrameVelocity(model, data, fid, frame)
            acc = pin.getFrameClassicalAcceleration(model, data, fid, frame)
            p[i] = oMf.translation
            R[i] = oMf.rotation
            v[i] = vel.linear
            w[i] = vel.angular
            a[i] = acc.linear
            alpha[i] = acc.angular
        return {"p": p, "R": R, "v": v, "w": w, "a": a, "alpha": alpha}


#: the old name, kept for the code written when the Panda was the only robot
PandaModel = RobotModel


def build_robot_model(config: RobotConfig | str | Path | None = None) -> RobotModel:
    """Load the profile's URDF with Pinocchio, lock the fingers, and add the tray frame.

    Args:
        config: a RobotConfig, a profile name / path (:func:`load_robot_config`), or None (the Panda).

    Raises:
        ConfigError: a joint or frame named in the config does not exist in the URDF, or the URDF's
            actuated joints are not the profile's (a ``robot_description`` with other names).
    """
    cfg = config if isinstance(config, RobotConfig) else load_robot_config(
        DEFAULT_ROBOT if config is None else config)
    src = cfg.urdf_label
    field = "robot_description" if cfg.description is not None else "robot.urdf"
    try:
        full = pin.buildModelFromXML(cfg.urdf_text())
    except (RuntimeError, ValueError) as exc:
        raise ConfigError(f"Pinocchio cannot load {src}: {exc}", path=cfg.source, field=field) from exc
    q_ref = pin.neutral(full)
    lock_ids = []
    locked = dict(cfg.locked_joints)
    for name, value in cfg.locked_joints:
        if not full.existJointName(name):
            if cfg.description is not None or cfg.hand is not None:
                continue  # a description without the hand, or with the hand the profile adds (no fingers)
            raise ConfigError(f"joint '{name}' not in {src}", path=cfg.source, field="robot.locked_joints")
        jid = full.getJointId(name)
        lock_ids.append(jid)
        q_ref[full.joints[jid].idx_q] = value
    if cfg.description is not None:
        movable = [full.names[j] for j in range(1, full.njoints) if full.joints[j].nq > 0]
        missing = [n for n in cfg.joint_names if n not in movable]
        if missing:
            raise ConfigError(
                f"robot_description lacks the profile's joints {missing} (robot '{cfg.name}', arm_prefix "
                f"'{cfg.arm_prefix}'); its movable joints: {movable}", path=cfg.source, field="robot_description")
        # any other movable joint of a robot_description (e.g. the fingers of a hand the profile
        # does not list) is locked at its value in the profile, else at 0 within its limits
        for jid in range(1, full.njoints):
            jname = full.names[jid]
            if jname in cfg.joint_names or jname in locked or full.joints[jid].nq != 1:
                continue
            iq = full.joints[jid].idx_q
            q_ref[iq] = float(np.clip(0.0, full.lowerPositionLimit[iq], full.upperPositionLimit[iq]))
            lock_ids.append(jid)
    model = pin.buildReducedModel(full, lock_ids, q_ref)
    names = [model.names[i] for i in range(1, model.njoints)]
    if tuple(names) != cfg.joint_names:
        raise ConfigError(
            f"{src}'s actuated joints {names} differ from the profile's {list(cfg.joint_names)}"
            f" (robot '{cfg.name}', arm_prefix '{cfg.arm_prefix}')",
            path=cfg.source,
            field=field if cfg.description is not None else "robot.joint_names",
        )
    lim = cfg.limits
    if lim.position_lower is not None and lim.position_upper is not None:
        model.lowerPositionLimit = np.array(lim.position_lower, dtype=np.float64)
        model.upperPositionLimit = np.array(lim.position_upper, dtype=np.float64)
    if not model.existFrame(cfg.tray.parent_frame):
        raise ConfigError(
            f"frame '{cfg.tray.parent_frame}' not in {src}", path=cfg.source, field="tray.parent_frame"
        )
    parent = model.frames[model.getFrameId(cfg.tray.parent_frame)]
    local = pin.SE3(cfg.tray.rotation_matrix(), np.array(cfg.tray.xyz, dtype=np.float64))
    placement = parent.placement * local
    frame = pin.Frame(TRAY_FRAME, parent.parentJoint, placement, pin.FrameType.OP_FRAME)
    fid = model.addFrame(frame)
    return RobotModel(model=model, tray_frame_id=int(fid), config=cfg)


def build_panda_model(config: RobotConfig | None = None) -> RobotModel:
    """:func:`build_robot_model` under its old name (None: the Panda profile)."""
    return build_robot_model(config)
