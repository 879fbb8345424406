"""The Pinocchio model of the Panda with locked fingers and the tray frame.

This is the single source of the robot's geometry: the batched torch kinematics
(:mod:`cvmpc_ros.robot.kinematics`) are derived from it, and the MuJoCo scene compiles the
same URDF.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from cvmpc_ros.errors import ConfigError
from cvmpc_ros.robot.config import PandaConfig, load_panda_config

TRAY_FRAME = "tray"


@dataclass(frozen=True)
class PandaModel:
    """A reduced (7-DoF) Pinocchio model with a ``tray`` frame.

    Attributes:
        model: pinocchio.Model with nq = nv = 7 (fingers locked).
        tray_frame_id: index of the tray frame in ``model.frames``.
        config: the PandaConfig it was built from.
    """

    model: pin.Model
    tray_frame_id: int
    config: PandaConfig

    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def q_lower(self) -> np.ndarray:
        """(nq,) [rad] lower position limits from the URDF."""
        return np.array(self.model.lowerPositionLimit, dtype=np.float64)

    @property
    def q_upper(self) -> np.ndarray:
        """(nq,) [rad] upper position limits from the URDF."""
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


def build_panda_model(config: PandaConfig | None = None) -> PandaModel:
    """Load the URDF with Pinocchio, lock the fingers, and add the tray frame.

    Raises:
        ConfigError: a joint or frame named in the config does not exist in the URDF.
    """
    cfg = config if config is not None else load_panda_config()
    full = pin.buildModelFromUrdf(str(cfg.urdf))
    q_ref = pin.neutral(full)
    lock_ids = []
    for name, value in cfg.locked_joints:
        if not full.existJointName(name):
            raise ConfigError(f"joint '{name}' not in {cfg.urdf}", path=cfg.source, field="robot.locked_joints")
        jid = full.getJointId(name)
        lock_ids.append(jid)
        q_ref[full.joints[jid].idx_q] = value
    model = pin.buildReducedModel(full, lock_ids, q_ref)
    names = [model.names[i] for i in range(1, model.njoints)]
    if tuple(names) != cfg.joint_names:
        raise ConfigError(
            f"URDF's actuated joints {names} differ from the config's {list(cfg.joint_names)}",
            path=cfg.source,
            field="robot.joint_names",
        )
    if not model.existFrame(cfg.tray.parent_frame):
        raise ConfigError(
            f"frame '{cfg.tray.parent_frame}' not in {cfg.urdf}", path=cfg.source, field="tray.parent_frame"
        )
    parent = model.frames[model.getFrameId(cfg.tray.parent_frame)]
    local = pin.SE3(cfg.tray.rotation_matrix(), np.array(cfg.tray.xyz, dtype=np.float64))
    placement = parent.placement * local
    frame = pin.Frame(TRAY_FRAME, parent.parentJoint, placement, pin.FrameType.OP_FRAME)
    fid = model.addFrame(frame)
    return PandaModel(model=model, tray_frame_id=int(fid), config=cfg)
