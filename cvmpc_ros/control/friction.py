"""Contact forces of an object resting on the tray, and their friction-cone violation.

Paper Eq. 3 (gravito-inertial wrench, R_o ~ R_e) and Eq. 4 (F_C = G^+ w): for tray states of
any leading shape, the contact wrench that keeps the object fixed to the tray is

    f = m (a_c - g),   tau = J alpha + w x (J w)      (tray frame, about the CoM),
    a_c = a + alpha x (R c) + w x (w x (R c))           (CoM acceleration, world),

distributed over the contact points r_i of the footprint. Two distributions (chosen at
construction):

* ``pinv`` — the paper's literal F_C = G^+ w with the grasp matrix G (columns [I; (r_i - c)^x]).
  Min-norm spreads the tangential force equally over the contacts whatever their normal load,
  so it flags slip early: for the paper cube under pure horizontal acceleration at 0.73 mu g
  instead of mu g.
* ``proportional`` (default) — the same grasp-matrix balance, solved in two parts: the normal
  forces as the min-norm solution of the normal-force rows of G (force z and the two tilting
  moments, about the footprint centre), the tangential force split in proportion to the normal
  loads plus the min-norm torsion share. Under translation the per-contact cone test then
  equals the rigid body's exact slip condition ||f_t|| <= mu f_n, and a negative normal force
  still marks lift-off / tipping.

Per contact the violation is max(0, ||f_t|| - mu f_n) + max(0, -f_n).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from cvmpc_ros.control.vector_ops import norm, rotate_back
from cvmpc_ros.objects import ObjectSpec
from cvmpc_ros.robot.kinematics import TrayState
from cvmpc_ros.yamlio import ranged

GRAVITY = 9.81  #: [m/s^2]


@dataclass(frozen=True)
class FrictionModelConfig:
    contact_inset: float = ranged(0.005, ge=0.0)  #: [m] contact points shrunk towards the footprint centre
    mu_margin: float = ranged(0.0, ge=0.0, lt=1.0)  #: [-] the model uses mu * (1 - mu_margin): 1 leaves no friction
    #: [-] contact points on a cylinder's rim (>= 3: fewer span no area, so no tipping torque)
    rim_points: int = ranged(8, ge=3)
    distribution: str = "proportional"  #: 'proportional' or 'pinv' (the paper's G^+ w)


def _skew(u: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])


class FrictionConeModel:
    """The object's contact model in the tray frame (constant, since the object sits still on it).

    Args:
        obj: the object's nominal properties (mass, CoM, mu, footprint) — the model's belief.
    """

    def __init__(self, obj: ObjectSpec, cfg: FrictionModelConfig | None = None,
                 dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu"):
        self.cfg = cfg or FrictionModelConfig()
        self.obj = obj
        com = obj.com
        pts = obj.contact_points(self.cfg.contact_inset, self.cfg.rim_points)  # (n, 3)
        n = pts.shape[0]
        G = np.zeros((6, 3 * n))
        for i, r in enumerate(pts):
            G[:3, 3 * i:3 * i + 3] = np.eye(3)
            G[3:, 3 * i:3 * i + 3] = _skew(r - com)
        self.n_contacts = n
        self.mu = float(obj.mu * (1.0 - self.cfg.mu_margin))
        self.weight = float(obj.mass * GRAVITY)  #: [N] normalises the violation

        def t(x: np.ndarray) -> torch.Tensor:
            return torch.as_tensor(x, dtype=dtype, device=device)

        self._Gpinv_T = t(np.linalg.pinv(G).T)  # (6, 3n)
        # Normal-force rows about the footprint centre O: sum fz, sum y fz = tau_x, -sum x fz = tau_y.
        A = np.stack([np.ones(n), pts[:, 1], -pts[:, 0]])  # (3, n)
        self._Apinv_T = t(np.linalg.pinv(A).T)  # (3, n)
        perp = np.stack([-pts[:, 1], pts[:, 0]], axis=1)  # z x r_i, (n, 2)
        self._torsion = t(perp / np.sum(pts[:, :2] ** 2))  # (n, 2) per unit torsion
        self._pts_xy = t(pts[:, :2])  # (n, 2)
        if self.cfg.distribution not in ("proportional", "pinv"):
            raise ValueError(f"unknown contact-force distribution '{self.cfg.distribution}'")
        self._forces = self._forces_pinv if self.cfg.distribution == "pinv" else self._forces_prop
        self._com = t(com)
        self._J = t(obj.inertia())
        self._g = t(np.array([0.0, 0.0, -GRAVITY]))
        self._m = float(obj.mass)

    def contact_wrench(self, tray: TrayState) -> torch.Tensor:
        """(..., 6) [N, N m] contact wrench on the object, tray frame, about the CoM."""
        R = tray.R
        # Express the motion in the tray frame once, then everything is local.
        a = rotate_back(R, tray.a - self._g)  # a - g, tray frame
        w = rotate_back(R, tray.w)
        al = rotate_back(R, tray.alpha)
        c = self._com.expand_as(w)
        wc = torch.linalg.cross(w, c, dim=-1)
        a_c = a + torch.linalg.cross(al, c, dim=-1) + torch.linalg.cross(w, wc, dim=-1)
        f = self._m * a_c
        Jw = w @ self._J.T
        tau = al @ self._J.T + torch.linalg.cross(w, Jw, dim=-1)
        return torch.cat([f, tau], dim=-1)

    def contact_forces(self, tray: TrayState) -> torch.Tensor:
        """(..., n, 3) [N] contact forces (tray frame) at the footprint's contact points."""
        return self._forces(self.contact_wrench(tray))

    def _forces_pinv(self, wrench: torch.Tensor) -> torch.Tensor:
        F = wrench @ self._Gpinv_T
        return F.reshape(*F.shape[:-1], self.n_contacts, 3)

    def _forces_prop(self, wrench: torch.Tensor) -> torch.Tensor:
        f, tau_c = wrench[..., :3], wrench[..., 3:]
        tau_o = tau_c + torch.linalg.cross(self._com.expand_as(f), f, dim=-1)  # about O
        fn = torch.stack([f[..., 2], tau_o[..., 0], tau_o[..., 1]], dim=-1) @ self._Apinv_T  # (..., n)
        load = torch.clamp(fn, min=0.0)
        total = load.sum(-1, keepdim=True)
        share = torch.where(total > 0, load / torch.clamp(total, min=1e-12), 1.0 / self.n_contacts)
        ft = share.unsqueeze(-1) * f[..., None, :2]  # (..., n, 2)
        # The load-weighted split has a torsion of its own about O; the min-norm torsion share
        # makes up the difference, so sum r_i x f_i = tau_O exactly.
        tz = (self._pts_xy[:, 0] * ft[..., 1] - self._pts_xy[:, 1] * ft[..., 0]).sum(-1)
        ft = ft + (tau_o[..., 2] - tz)[..., None, None] * self._torsion
        return torch.cat([ft, fn.unsqueeze(-1)], dim=-1)

    def violation(self, tray: TrayState) -> torch.Tensor:
        """(...,) [-] summed cone violation over the contacts, in units of the object's weight."""
        F = self.contact_forces(tray)
        ft = norm(F[..., :2])
        fn = F[..., 2]
        v = torch.relu(ft - self.mu * fn) + torch.relu(-fn)
        return v.sum(-1) / self.weight
