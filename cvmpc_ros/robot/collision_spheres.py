"""Collision spheres on the arm and the tray, and their world positions for batches of joint states.

The links, the hand and the tray are covered by spheres fixed to frames of the Pinocchio model
(:mod:`cvmpc_ros.robot.model`), listed in ``config/collision.yaml``. A sphere names its frame
robot-independently:

* ``joint1`` .. ``joint7``: the frame of the i-th actuated joint (in the Franka URDFs the frame of
  link i, which that joint moves);
* ``hand``: the tray's parent frame (``tray.parent_frame`` of the robot profile);
* ``tray``: the tray frame (origin at the centre of the tray's top surface, z its normal).

:class:`SphereKinematics` computes the sphere centres for joint states of any leading shape in
torch, states first: one rotation (Rodrigues, from the model's joint placements and axes) and one
3x3 product per joint, then one gather of the joint frames for all spheres; for a few states (the
knots the motion bounds check) :meth:`SphereKinematics.centers_numpy` does the same in numpy, with
homogeneous 4x4 transforms. Every constant comes from the model; nothing but the spheres themselves
is typed here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from cvmpc_ros.errors import ConfigError
from cvmpc_ros.paths import config_dir
from cvmpc_ros.robot.kinematics import joint_axis, skew
from cvmpc_ros.robot.model import PandaModel
from cvmpc_ros.yamlio import Fields, load_yaml

#: frames a sphere may be fixed to (see the module docstring)
FRAMES = (*(f"joint{i}" for i in range(1, 8)), "hand", "tray")


@dataclass(frozen=True)
class Sphere:
    """A sphere fixed to a frame of the robot."""

    frame: str  #: one of :data:`FRAMES`
    center: tuple[float, float, float]  #: [m] in that frame
    radius: float  #: [m] >= 0 (0: a point)


def load_spheres(path: str | Path | None = None) -> tuple[Sphere, ...]:
    """The spheres of ``config/collision.yaml`` (or ``path``): a list ``spheres`` of mappings
    ``{frame, center: [x, y, z], radius}``.

    Raises:
        ConfigError: naming the entry and the file for an unknown frame, a malformed centre or a
            negative radius.
    """
    p = Path(path) if path is not None else config_dir() / "collision.yaml"
    data = load_yaml(p)
    raw = data.get("spheres")
    if not isinstance(raw, list) or not raw:
        raise ConfigError("expected a non-empty list of spheres", path=p, field="spheres")
    out = []
    for i, entry in enumerate(raw):
        name = f"spheres[{i}]"
        if not isinstance(entry, dict):
            raise ConfigError("expected a mapping {frame, center, radius}", path=p, field=name)
        unknown = set(entry) - {"frame", "center", "radius"}
        if unknown:
            raise ConfigError(f"unknown field(s) {sorted(unknown)}; known: center, frame, radius", path=p,
                              field=name)
        f = Fields(entry, p, name + ".")
        frame = f.str("frame", choices=FRAMES)
        c = f.floats("center", length=3)
        out.append(Sphere(frame=frame, center=(c[0], c[1], c[2]), radius=f.float("radius", ge=0.0)))
    return tuple(out)


class SphereKinematics:
    """World centres of :class:`Sphere` s for batches of joint states (module docstring).

    Args:
        panda: the Pinocchio model (every placement and axis is read from it).
        spheres: the spheres.
        dtype, device: of the tensors.
    """

    def __init__(self, panda: PandaModel, spheres: tuple[Sphere, ...], dtype: torch.dtype = torch.float64,
                 device: str | torch.device = "cpu"):
        model = panda.model
        if model.njoints - 1 != model.nq or model.nq != model.nv or model.nq != 7:
            raise ValueError("SphereKinematics expects a serial chain of 7 one-DoF joints")
        self.nq = int(model.nq)
        self.dtype = dtype
        self.device = torch.device(device)
        self.spheres = tuple(spheres)
        k0, k1, k2, trans = [], [], [], []
        for j in range(1, model.njoints):
            if model.parents[j] != j - 1:
                raise ValueError("SphereKinematics expects joint j's parent to be joint j-1")
            M = model.jointPlacements[j]
            K = skew(joint_axis(model.joints[j]))
            Rp = np.array(M.rotation)
            k0.append(Rp)
            k1.append(Rp @ K)
            k2.append(Rp @ K @ K)
            trans.append(np.array(M.translation))
        hand_name = panda.config.tray.parent_frame
        if not model.existFrame(hand_name):
            raise ValueError(f"frame '{hand_name}' (the tray's parent) is not in the model")
        fixed = {"hand": model.frames[model.getFrameId(hand_name)], "tray": model.frames[panda.tray_frame_id]}
        idx, centers = [], []
        for s in self.spheres:
            c = np.array(s.center, dtype=np.float64)
            if s.frame.startswith("joint"):
                idx.append(int(s.frame[5:]) - 1)
                centers.append(c)
            else:
                fr = fixed[s.frame]
                idx.append(int(fr.parentJoint) - 1)
                centers.append(np.array(fr.placement.rotation) @ c + np.array(fr.placement.translation))

        def t(x: object) -> torch.Tensor:
            return torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=dtype, device=self.device)

        self._k0, self._k1, self._k2, self._t = t(k0), t(k1), t(k2), t(trans)  # (nq, 3, 3), (nq, 3)
        # the same constants for :meth:`centers_numpy`, float64 numpy, homogeneous: each joint's
        # [placement * rotation, translation; 0 0 0 1] = L0 + sin q L1 + (1 - cos q) L2
        nq = self.nq
        self._hom = np.zeros((3, nq, 4, 4))
        self._hom[0, :, :3, :3], self._hom[1, :, :3, :3], self._hom[2, :, :3, :3] = k0, k1, k2
        self._hom[0, :, :3, 3] = trans
        self._hom[0, :, 3, 3] = 1.0
        self._idx_np = np.array(idx, dtype=np.intp)
        self._c_hom = np.concatenate([np.reshape(np.array(centers, dtype=np.float64), (-1, 3)),
                                      np.ones((len(centers), 1))], axis=1)  # (S, 4)
        self._idx = torch.as_tensor(idx, dtype=torch.long, device=self.device)  # (S,) joint of each sphere
        self._c = t(np.reshape(centers, (-1, 3)))  # (S, 3) centres in their joint's frame
        self.radii = t([s.radius for s in self.spheres])  #: (S,) [m]
        #: a label per sphere: its frame and its index among that frame's spheres, e.g. ``joint4[2]``
        self.labels = tuple(f"{s.frame}[{sum(o.frame == s.frame for o in self.spheres[:i])}]"
                            for i, s in enumerate(self.spheres))

    def joint_frames(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """World rotations (..., nq, 3, 3) and origins (..., nq, 3) of the joint frames at q (..., nq)."""
        if q.shape[-1] != self.nq:
            raise ValueError(f"expected last dimension {self.nq}, got shape {tuple(q.shape)}")
        shape = tuple(q.shape[:-1])
        qf = q.reshape(-1, self.nq).to(self.dtype)
        s, c1 = torch.sin(qf)[..., None, None], (1.0 - torch.cos(qf))[..., None, None]  # (M, nq, 1, 1)
        local = self._k0 + s * self._k1 + c1 * self._k2  # (M, nq, 3, 3): placement * joint rotation
        Rs, ps = [], []
        R, p = local[:, 0], self._t[0].expand(qf.shape[0], 3)
        Rs.append(R)
        ps.append(p)
        for i in range(1, self.nq):
            p = p + R @ self._t[i]
            R = R @ local[:, i]
            Rs.append(R)
            ps.append(p)
        return torch.stack(Rs, 1).reshape(*shape, self.nq, 3, 3), torch.stack(ps, 1).reshape(*shape, self.nq, 3)

    def centers(self, q: torch.Tensor) -> torch.Tensor:
        """(..., S, 3) [m] world centres of the spheres at q (..., nq)."""
        R, p = self.joint_frames(q)
        Rs, ps = R[..., self._idx, :, :], p[..., self._idx, :]  # (..., S, 3, 3), (..., S, 3)
        return ps + (Rs @ self._c[..., None])[..., 0]

    def centers_numpy(self, q: np.ndarray) -> np.ndarray:
        """(M, S, 3) [m] world centres of the spheres at q (M, nq), in float64 numpy: :meth:`centers`
        to rounding (1e-15 m), for a few states, where the overhead of the torch calls would dominate."""
        q = np.asarray(q, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.nq:
            raise ValueError(f"expected shape (M, {self.nq}), got {q.shape}")
        h0, h1, h2 = self._hom
        local = h0 + np.sin(q)[..., None, None] * h1 + (1.0 - np.cos(q))[..., None, None] * h2  # (M, nq, 4, 4)
        H = np.empty_like(local)  # world <- joint i
        H[:, 0] = local[:, 0]
        for i in range(1, self.nq):
            np.matmul(H[:, i - 1], local[:, i], out=H[:, i])
        return np.einsum("msij,sj->msi", H[:, self._idx_np, :3, :], self._c_hom)
