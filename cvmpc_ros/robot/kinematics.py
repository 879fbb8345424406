"""Batched, exact tray kinematics in torch, derived from the Pinocchio model.

For joint states (q, dq, ddq) of any leading shape ``(...)`` the forward recursion gives the
tray frame's pose, velocity, acceleration and Jacobian, all world-aligned at the tray origin
(Pinocchio's ``LOCAL_WORLD_ALIGNED``). Nothing is hand-typed: joint placements, axes and the
tray placement are read from :class:`~cvmpc_ros.robot.model.PandaModel`. No finite differences.

Recursion (world frame, link i-1 -> joint i at the child origin, offset r = R_{i-1} p_i):
    v_i = v_{i-1} + w_{i-1} x r
    a_i = a_{i-1} + alpha_{i-1} x r + w_{i-1} x (w_{i-1} x r)       (classical acceleration)
    z_i = R_{i-1} M_i axis_i
    alpha_i = alpha_{i-1} + z_i ddq_i + (w_{i-1} x z_i) dq_i
    w_i = w_{i-1} + z_i dq_i
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from cvmpc_ros.robot.model import PandaModel


class TrayState(NamedTuple):
    """Tray state, world frame, at the tray origin. Shapes for leading batch shape ``(...)``."""

    p: torch.Tensor  #: (..., 3) [m] position
    R: torch.Tensor  #: (..., 3, 3) rotation world <- tray
    v: torch.Tensor  #: (..., 3) [m/s] linear velocity
    w: torch.Tensor  #: (..., 3) [rad/s] angular velocity
    a: torch.Tensor  #: (..., 3) [m/s^2] classical linear acceleration
    alpha: torch.Tensor  #: (..., 3) [rad/s^2] angular acceleration


def _joint_axis(joint: object) -> np.ndarray:
    """Unit rotation axis of a Pinocchio revolute joint model, in its own frame."""
    name = joint.shortname()  # type: ignore[attr-defined]
    axes = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}
    if name in axes:
        return np.array(axes[name])
    if name == "JointModelRevoluteUnaligned":
        ax = np.array(joint.axis, dtype=np.float64)  # type: ignore[attr-defined]
        return ax / np.linalg.norm(ax)
    raise ValueError(f"unsupported joint type {name}: only revolute joints are handled")


def _skew(u: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])


class TrayKinematics:
    """Forward kinematics of the tray frame for batches of joint states on one torch device.

    Args:
        panda: the Pinocchio model (source of every constant).
        dtype: torch.float32 or torch.float64.
        device: any torch device.
    """

    def __init__(self, panda: PandaModel, dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu"):
        model = panda.model
        if model.njoints - 1 != model.nq or model.nq != model.nv:
            raise ValueError("TrayKinematics expects a serial chain of 1-DoF joints")
        self.nq = int(model.nq)
        self.dtype = dtype
        self.device = torch.device(device)
        p_list, a_list, k0, k1, k2 = [], [], [], [], []
        for j in range(1, model.njoints):
            if model.parents[j] != j - 1:
                raise ValueError("TrayKinematics expects joint j's parent to be joint j-1")
            M = model.jointPlacements[j]
            axis = _joint_axis(model.joints[j])
            K = _skew(axis)
            Rp = np.array(M.rotation)
            # Rp @ Rot(axis, q) = Rp + sin(q) Rp K + (1 - cos(q)) Rp K^2   (Rodrigues)
            k0.append(Rp)
            k1.append(Rp @ K)
            k2.append(Rp @ K @ K)
            p_list.append(np.array(M.translation))
            a_list.append(axis)
        frame = model.frames[panda.tray_frame_id]
        if frame.parentJoint != model.njoints - 1:
            raise ValueError("the tray frame must be attached to the last joint")

        def t(x: np.ndarray | list[np.ndarray]) -> torch.Tensor:
            return torch.as_tensor(np.asarray(x), dtype=dtype, device=self.device)

        self._p = t(p_list)  # (nq, 3) joint origin in parent joint frame
        self._axis = t(a_list)  # (nq, 3)
        self._k0, self._k1, self._k2 = t(k0), t(k1), t(k2)  # (nq, 3, 3)
        self._tray_p = t(np.array(frame.placement.translation))  # (3,)
        self._tray_R = t(np.array(frame.placement.rotation))  # (3, 3)

    def _check(self, q: torch.Tensor) -> None:
        if q.shape[-1] != self.nq:
            raise ValueError(f"expected last dimension {self.nq}, got shape {tuple(q.shape)}")

    def forward(self, q: torch.Tensor, dq: torch.Tensor, ddq: torch.Tensor) -> TrayState:
        """Tray state for (q, dq, ddq), each (..., nq) [rad, rad/s, rad/s^2]."""
        self._check(q)
        state, _, _ = self._recurse(q, dq, ddq, need_axes=False)
        return state

    __call__ = forward

    def pose(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Tray position (..., 3) [m] and rotation (..., 3, 3) for q (..., nq)."""
        self._check(q)
        R, p = self._chain(q)
        return p, R

    def jacobian(self, q: torch.Tensor) -> torch.Tensor:
        """(..., 6, nq) world-aligned tray Jacobian [linear; angular] at q (..., nq)."""
        self._check(q)
        zeros = torch.zeros_like(q)
        state, z, origins = self._recurse(q, zeros, zeros, need_axes=True)
        lin = torch.linalg.cross(z, state.p.unsqueeze(-2) - origins, dim=-1)  # (..., nq, 3)
        return torch.cat([lin, z], dim=-1).transpose(-1, -2)

    def forward_with_jacobian(
        self, q: torch.Tensor, dq: torch.Tensor, ddq: torch.Tensor
    ) -> tuple[TrayState, torch.Tensor]:
        """Tray state and (..., 6, nq) Jacobian in one recursion."""
        self._check(q)
        state, z, origins = self._recurse(q, dq, ddq, need_axes=True)
        lin = torch.linalg.cross(z, state.p.unsqueeze(-2) - origins, dim=-1)
        return state, torch.cat([lin, z], dim=-1).transpose(-1, -2)

    def _chain(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        shape = q.shape[:-1]
        R = torch.eye(3, dtype=q.dtype, device=q.device).expand(*shape, 3, 3)
        p = torch.zeros(*shape, 3, dtype=q.dtype, device=q.device)
        s, c1 = torch.sin(q), 1.0 - torch.cos(q)
        for i in range(self.nq):
            p = p + (R @ self._p[i].unsqueeze(-1)).squeeze(-1)
            Rj = self._k0[i] + s[..., i, None, None] * self._k1[i] + c1[..., i, None, None] * self._k2[i]
            R = R @ Rj
        p = p + (R @ self._tray_p.unsqueeze(-1)).squeeze(-1)
        return R @ self._tray_R, p

    def _recurse(
        self, q: torch.Tensor, dq: torch.Tensor, ddq: torch.Tensor, need_axes: bool
    ) -> tuple[TrayState, torch.Tensor, torch.Tensor]:
        shape = torch.broadcast_shapes(q.shape, dq.shape, ddq.shape)[:-1]
        q = q.expand(*shape, self.nq)
        dq = dq.expand(*shape, self.nq)
        ddq = ddq.expand(*shape, self.nq)
        zero3 = torch.zeros(*shape, 3, dtype=q.dtype, device=q.device)
        R = torch.eye(3, dtype=q.dtype, device=q.device).expand(*shape, 3, 3)
        p, v, a, w, alpha = zero3, zero3, zero3, zero3, zero3
        s, c1 = torch.sin(q), 1.0 - torch.cos(q)
        zs, ps = [], []
        cross = torch.linalg.cross
        for i in range(self.nq):
            r = (R @ self._p[i].unsqueeze(-1)).squeeze(-1)
            wr = cross(w, r, dim=-1)
            v = v + wr
            a = a + cross(alpha, r, dim=-1) + cross(w, wr, dim=-1)
            p = p + r
            Rj = self._k0[i] + s[..., i, None, None] * self._k1[i] + c1[..., i, None, None] * self._k2[i]
            # The axis is invariant under its own rotation: z = R_{i-1} Rp axis.
            z = (R @ (self._k0[i] @ self._axis[i]).unsqueeze(-1)).squeeze(-1)
            alpha = alpha + z * ddq[..., i, None] + cross(w, z, dim=-1) * dq[..., i, None]
            w = w + z * dq[..., i, None]
            R = R @ Rj
            if need_axes:
                zs.append(z)
                ps.append(p)
        r = (R @ self._tray_p.unsqueeze(-1)).squeeze(-1)
        wr = cross(w, r, dim=-1)
        v = v + wr
        a = a + cross(alpha, r, dim=-1) + cross(w, wr, dim=-1)
        p = p + r
        R = R @ self._tray_R
        state = TrayState(p=p, R=R, v=v, w=w, a=a, alpha=alpha)
        if not need_axes:
            return state, zero3, zero3
        return state, torch.stack(zs, dim=-2), torch.stack(ps, dim=-2)


def tilt_angle(R: torch.Tensor) -> torch.Tensor:
    """(...,) [rad] angle between the tray normal (R[..., :, 2]) and world +z."""
    return torch.arccos(torch.clamp(R[..., 2, 2], -1.0, 1.0))
