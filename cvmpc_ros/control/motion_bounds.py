"""Where the sent trajectory may go: the tray inside the workspace box, every part clear of the table.

:class:`MotionBounds` checks the knots of a message before the controller loop sends it
(:class:`~cvmpc_ros.control.loop.ControlLoop`): every knot — the committed ones, the MPC's new
knot and plan, and the braking tail — not only the goal. At each knot

* the tray origin (the centre of its top surface, the point the goal box bounds) lies inside the
  workspace box (``config/workspace.yaml``) grown by ``box_margin``;
* every collision sphere (:mod:`cvmpc_ros.robot.collision_spheres`: links, hand, tray) lies at
  least ``table_clearance`` above the table plane ``z = table_height`` (world frame).

A trajectory that starts outside (a start pose outside the box, e.g. the 'left' start, or an arm
found nearer the table than the clearance — the column of link 1 stands on it) may not go further
out than its first knot, sphere by sphere: it may move back in, never further out.

:class:`BoundsCost` prices the same two bounds on the MPC's rollouts from their tray states alone
(the tray origin and the tray's own spheres), so that the optimizer keeps away from them; the
links are left to the check (their spheres over the N x H rollout states cost about 5 ms a step on
this CPU, as much as the tray kinematics itself).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch

from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.control.workspace import Workspace
from cvmpc_ros.robot.collision_spheres import Sphere, SphereKinematics
from cvmpc_ros.robot.model import PandaModel
from cvmpc_ros.yamlio import ranged

#: [m] how much further out than its first knot a knot may be (rounding)
TOLERANCE = 1e-6


@dataclass(frozen=True)
class MotionBoundsConfig:
    """The table plane and the box margin (controller node parameters)."""

    table_height: float = ranged(0.0, ge=-2.0, le=2.0)  #: [m] world z of the table top (the base stands on it: 0)
    table_clearance: float = ranged(0.02, ge=0.0, le=0.5)  #: [m] every sphere's lowest point at least this above it
    #: [m] how far the tray origin may pass the workspace box (the approach of a goal on its face overshoots)
    box_margin: float = ranged(0.03, ge=0.0, le=0.5)
    cost_weight: float = ranged(1e5, ge=0.0)  #: [1/m^2] of :class:`BoundsCost` (0: no cost term)


class MotionBounds:
    """The check of the module docstring.

    Args:
        cfg: table plane, clearance, box margin.
        panda: the robot model.
        spheres: the collision spheres.
        workspace: the box of the tray origin.
    """

    def __init__(self, cfg: MotionBoundsConfig, panda: PandaModel, spheres: tuple[Sphere, ...],
                 workspace: Workspace):
        self.cfg = cfg
        self.workspace = workspace
        # the tray origin rides along as a last sphere of radius 0
        self.kin = SphereKinematics(panda, (*spheres, Sphere("tray", (0.0, 0.0, 0.0), 0.0)), dtype=torch.float64)
        self.n_spheres = len(spheres)
        self.lo = np.asarray(workspace.lower, dtype=np.float64) - cfg.box_margin
        self.hi = np.asarray(workspace.upper, dtype=np.float64) + cfg.box_margin
        self.floor = cfg.table_height + cfg.table_clearance  #: [m] the lowest a sphere may reach
        self._radii = self.kin.radii.numpy()[: self.n_spheres]

    def excursions(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For knots q (n, nq): (n,) [m] how far the tray origin is outside the grown box and (n, S)
        [m] how far each sphere reaches below the floor (table + clearance), 0 where inside."""
        c = self.kin.centers(torch.from_numpy(np.array(q, dtype=np.float64))).numpy()  # (n, S + 1, 3)
        tray = c[:, -1]
        box = np.max(np.maximum(np.maximum(self.lo - tray, tray - self.hi), 0.0), axis=1)
        depth = np.maximum(self.floor - (c[:, : self.n_spheres, 2] - self._radii), 0.0)  # (n, S)
        return box, depth

    def check(self, q: np.ndarray, times: np.ndarray | None = None) -> str:
        """'' when the knots q (n, nq) keep the bounds (none further out than the first), else why not:
        the first knot that does not, and by how much. ``times`` [s] (n,): the knots' times to name."""
        q = np.asarray(q, dtype=np.float64)
        if len(q) == 0:
            return ""
        box, depth = self.excursions(q)
        bad_box = box > box[0] + TOLERANCE
        worse = depth - depth[0]  # (n, S) deeper than at the first knot
        bad_table = np.any(worse > TOLERANCE, axis=1)
        if not (np.any(bad_box) or np.any(bad_table)):
            return ""
        j = int(np.argmax(bad_box | bad_table))
        at = f"knot {j}" + (f" (+{float(times[j]):.2f} s)" if times is not None else "")
        if bad_box[j]:
            return (f"{at}: the tray would be {box[j] * 1e3:.1f} mm outside the workspace box "
                    f"{list(self.workspace.lower)} .. {list(self.workspace.upper)} m (margin "
                    f"{self.cfg.box_margin * 1e3:.0f} mm)")
        s = int(np.argmax(worse[j]))
        return (f"{at}: sphere {self.kin.labels[s]} would come {depth[j, s] * 1e3:.1f} mm too near the "
                f"table (z {self.cfg.table_height:g} m, clearance {self.cfg.table_clearance * 1e3:.0f} mm)")


class BoundsCost:
    """weight * (box excursion of the tray origin^2 + depth of the lowest tray sphere below the
    floor^2) per rollout state: zero inside the box proper (no margin) and above the floor."""

    name: ClassVar[str] = "motion_bounds"
    needs_jacobian: ClassVar[bool] = False

    def __init__(self, bounds: MotionBounds, dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu"):
        dev = torch.device(device)

        def t(x: object) -> torch.Tensor:
            return torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=dtype, device=dev)

        self.weight = bounds.cfg.cost_weight
        self.lo, self.hi = t(bounds.workspace.lower), t(bounds.workspace.upper)
        tray = [s for s in bounds.kin.spheres[: bounds.n_spheres] if s.frame == "tray"]
        self.c = t([s.center for s in tray]).reshape(-1, 3)  # (T, 3) in the tray frame
        self.floor = t([bounds.floor + s.radius for s in tray])  # (T,) the lowest each centre may be

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        p, R = traj.tray.p, traj.tray.R  # (N, H, 3), (N, H, 3, 3)
        out = torch.relu(self.lo - p) + torch.relu(p - self.hi)
        cost = out.square().sum(-1)
        if self.c.shape[0]:
            z = p[..., 2:3] + R[..., 2, :] @ self.c.T  # (N, H, T) world z of the tray spheres
            cost = cost + torch.relu(self.floor - z).amax(-1).square()
        return self.weight * cost
