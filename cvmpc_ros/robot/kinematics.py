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

Layout: inside the recursion the M = prod(...) states are the *last* axis: a vector is (5, M),
its rows x, y, z, x, y (so the shifted rows of a cross product are slices), a rotation is stored
transposed, (3, 3, M). Every op then runs over M contiguous values, and all that joint i needs
from R_{i-1} is one (11, 3) @ (3, 3 M) matmul. With the states first, (..., 3), and
batched 3x3 products the same recursion ran about 4x slower on a CPU (small-tensor dispatch and
unvectorised inner dimensions of 3). Results are returned states first, (..., 3).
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


def joint_axis(joint: object) -> np.ndarray:
    """Unit rotation axis of a Pinocchio revolute joint model, in its own frame."""
    name = joint.shortname()  # type: ignore[attr-defined]
    axes = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}
    if name in axes:
        return np.array(axes[name])
    if name == "JointModelRevoluteUnaligned":
        ax = np.array(joint.axis, dtype=np.float64)  # type: ignore[attr-defined]
        return ax / np.linalg.norm(ax)
    raise ValueError(f"unsupported joint type {name}: only revolute joints are handled")


def skew(u: np.ndarray) -> np.ndarray:
    """(3, 3) the cross-product matrix of u (3,): skew(u) @ x = u x x."""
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
            axis = joint_axis(model.joints[j])
            K = skew(axis)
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

        # What joint i needs from its parent's rotation R_{i-1}, as one block B_i (3, 11):
        #   R_{i-1} B_i = [offset r_i = R p_i | axis z_i = R Rp axis | R Rp | R Rp K | R Rp K^2],
        # the last three the Rodrigues terms of R_i (the axis is invariant under its own rotation).
        # Stored transposed (11, 3), as the recursion multiplies it from the left onto (3, M) rows.
        blocks = [np.concatenate([p_list[i][:, None], (k0[i] @ a_list[i])[:, None], k0[i], k1[i], k2[i]], axis=1)
                  for i in range(self.nq)]
        self._blocks_t = t([b.T for b in blocks])  # (nq, 11, 3)
        tray_p, tray_R = np.array(frame.placement.translation), np.array(frame.placement.rotation)
        self._tray_t = t(np.concatenate([tray_p[:, None], tray_R], axis=1).T)  # (4, 3): [p | R]^T

    def _check(self, q: torch.Tensor) -> None:
        if q.shape[-1] != self.nq:
            raise ValueError(f"expected last dimension {self.nq}, got shape {tuple(q.shape)}")

    def forward(self, q: torch.Tensor, dq: torch.Tensor, ddq: torch.Tensor) -> TrayState:
        """Tray state for (q, dq, ddq), each (..., nq) [rad, rad/s, rad/s^2]."""
        self._check(q)
        state, _ = self._recurse(q, dq, ddq, need_jacobian=False)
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
        _, jac = self._recurse(q, zeros, zeros, need_jacobian=True)
        assert jac is not None
        return jac

    def forward_with_jacobian(
        self, q: torch.Tensor, dq: torch.Tensor, ddq: torch.Tensor
    ) -> tuple[TrayState, torch.Tensor]:
        """Tray state and (..., 6, nq) Jacobian in one recursion."""
        self._check(q)
        state, jac = self._recurse(q, dq, ddq, need_jacobian=True)
        assert jac is not None
        return state, jac

    # ------------------------------------------------------------ recursion, states last (see module doc)
    def _joint(self, Rt: torch.Tensor | None, i: int, s: torch.Tensor, c1: torch.Tensor
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Joint i from its parent's rotation, transposed (3, 3, M) (None for the base: identity):
        the offset r_i (5, M) and world axis z_i (5, M), row-padded, and the joint's rotation,
        transposed (3, 3, M), for sin q_i and 1 - cos q_i (M,)."""
        bt = self._blocks_t[i]  # (11, 3)
        if Rt is None:
            C = bt.unsqueeze(-1)  # (11, 3, 1): R = I
            r, z = _pad(C[0]).expand(5, s.shape[0]), _pad(C[1]).expand(5, s.shape[0])
        else:
            C = (bt @ Rt.view(3, -1)).view(11, 3, -1)  # (11, 3, M): one matmul for all states
            r, z = _pad(C[0]), _pad(C[1])
        Ri = torch.addcmul(torch.addcmul(C[2:5], s, C[5:8]), c1, C[8:11])
        return r, z, Ri

    def _chain(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        shape = tuple(q.shape[:-1])
        qt = _states_last(q, shape, self.nq)
        s, c1 = torch.sin(qt), 1.0 - torch.cos(qt)
        r, _, Rt = self._joint(None, 0, s[0], c1[0])
        p = r
        for i in range(1, self.nq):
            r, _, Rt = self._joint(Rt, i, s[i], c1[i])
            p = p + r
        C = (self._tray_t @ Rt.view(3, -1)).view(4, 3, -1)  # [R p_tray | (R R_tray)^T]
        return _rot_out(C[1:], shape), _vec_out(p[:3] + C[0], shape)

    def _recurse(
        self, q: torch.Tensor, dq: torch.Tensor, ddq: torch.Tensor, need_jacobian: bool
    ) -> tuple[TrayState, torch.Tensor | None]:
        shape = tuple(torch.broadcast_shapes(q.shape, dq.shape, ddq.shape)[:-1])
        nq = self.nq
        qt, dqt, ddqt = (_states_last(x, shape, nq) for x in (q, dq, ddq))
        s, c1 = torch.sin(qt), 1.0 - torch.cos(qt)
        # joint 0: the base is at rest (v = a = w = alpha = 0 before it)
        r, z, Rt = self._joint(None, 0, s[0], c1[0])
        p = r.clone()
        v = a = torch.zeros_like(p[:3])
        alpha, w = z * ddqt[0], z * dqt[0]
        zs, ps = [z], [p]
        for i in range(1, nq):
            r, z, Rt_next = self._joint(Rt, i, s[i], c1[i])
            wr = _pad(_cross(w, r))
            v = v + wr[:3]
            a = a + _cross(alpha, r) + _cross(w, wr)
            p = p + r
            alpha = torch.addcmul(torch.addcmul(alpha, z, ddqt[i]), _pad(_cross(w, z)), dqt[i])
            w = torch.addcmul(w, z, dqt[i])
            Rt = Rt_next
            zs.append(z)
            ps.append(p)
        C = (self._tray_t @ Rt.view(3, -1)).view(4, 3, -1)  # [R p_tray | (R R_tray)^T]
        r = _pad(C[0])
        wr = _pad(_cross(w, r))
        v = v + wr[:3]
        a = a + _cross(alpha, r) + _cross(w, wr)
        p = p + r
        state = TrayState(p=_vec_out(p, shape), R=_rot_out(C[1:], shape), v=_vec_out(v, shape),
                          w=_vec_out(w, shape), a=_vec_out(a, shape), alpha=_vec_out(alpha, shape))
        if not need_jacobian:
            return state, None
        Z = torch.stack(zs, dim=1)  # (5, nq, M) joint axes
        lin = _cross(Z, p.unsqueeze(1) - torch.stack(ps, dim=1))  # (3, nq, M): z_i x (p - o_i)
        jac = torch.cat([lin, Z[:3]], dim=0).permute(2, 0, 1).reshape(*shape, 6, nq)
        return state, jac


# Helpers of the states-last layout. A 3-vector is stored as its rows [x, y, z, x, y] (5, M), so
# that both cyclic shifts of a cross product are plain slices (no copies).
def _states_last(x: torch.Tensor, shape: tuple[int, ...], nq: int) -> torch.Tensor:
    """(..., nq) -> (nq, M)."""
    return x.expand(*shape, nq).reshape(-1, nq).T.contiguous()


def _cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """a x b (3, ...) of row-padded vectors (5, ...)."""
    return a[1:4] * b[2:5] - a[2:5] * b[1:4]


def _pad(c: torch.Tensor) -> torch.Tensor:
    """(3, ...) -> row-padded (5, ...)."""
    return torch.cat([c, c[:2]], dim=0)


def _vec_out(x: torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    """(3 or 5, M) -> (..., 3)."""
    return x[:3].T.reshape(*shape, 3)


def _rot_out(rt: torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    """Transposed rotations (3, 3, M) -> (..., 3, 3)."""
    return rt.permute(2, 1, 0).reshape(*shape, 3, 3)


def tilt_angle(R: torch.Tensor) -> torch.Tensor:
    """(...,) [rad] angle between the tray normal (R[..., :, 2]) and world +z."""
    return torch.arccos(torch.clamp(R[..., 2, 2], -1.0, 1.0))
