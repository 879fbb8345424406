"""Where the sent trajectory may go: the tray inside the workspace box, every part clear of the table.

:class:`MotionBounds` checks the knots of a message before the controller loop sends it
(:class:`~cvmpc_ros.control.loop.ControlLoop`): every knot — the committed ones, the MPC's new
knot and plan, and the braking tail — not only the goal. At each knot

* the tray origin (the centre of its top surface, the point the goal box bounds) lies inside the
  workspace box (``config/workspace.yaml``) grown by ``box_margin``;
* every collision sphere (:mod:`cvmpc_ros.robot.collision_spheres`: links, hand, tray) lies at
  least ``table_clearance`` above the table plane ``z = table_height`` (world frame).

Where the motion begins outside (a start pose outside the box, e.g. the 'left' start 5 cm off two
faces, or an arm found nearer the table than the clearance — the column of link 1 stands on it),
the bounds are measured from there: the tray may go ``box_margin`` beyond its excursion at the
*reference* state, each sphere no deeper than it was there (1 mm of rounding). The controller loop
takes the reference once per goal (the knot where the goal's motion begins; the start state before
the first goal), so a motion can move back in but never creep further out from one message to the
next; without one, :meth:`MotionBounds.check` takes the message's first knot.

:class:`BoundsCost` prices the same two bounds on the MPC's rollouts from their tray states alone
(the tray origin and the tray's own spheres), so that the optimizer keeps away from them; the
links are left to the check (their spheres over the N x H rollout states cost about 5 ms a step on
this CPU, as much as the tray kinematics itself). Since every message ends in a braking tail, which
the check sees too, the box is also priced at each state's stopping point ``p + v |v| / (2 a)``:
the optimizer slows down near a face of the box instead of planning a stop that would cross it.
Like the check, the cost prices going *further* out than the rollout's first state (per axis, per
tray sphere): a start outside the box is no reason to rush in (a cost on the excursion itself made
the optimizer throw the tray inward from the 'left' start, and its planned stops far out).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch

from cvmpc_ros.control.trajectory import RolloutTrajectory
from cvmpc_ros.control.vector_ops import norm
from cvmpc_ros.control.workspace import Workspace
from cvmpc_ros.robot.collision_spheres import Sphere, SphereKinematics
from cvmpc_ros.robot.model import PandaModel
from cvmpc_ros.yamlio import ranged

#: [m] how much deeper than at the reference a sphere may reach (rounding)
TOLERANCE = 1e-3


@dataclass(frozen=True)
class MotionBoundsConfig:
    """The table plane and the box margin (controller node parameters)."""

    table_height: float = ranged(0.0, ge=-2.0, le=2.0)  #: [m] world z of the table top (the base stands on it: 0)
    table_clearance: float = ranged(0.02, ge=0.0, le=0.5)  #: [m] every sphere's lowest point at least this above it
    #: [m] how far the tray origin may pass the workspace box (the approach of a goal on its face overshoots)
    box_margin: float = ranged(0.03, ge=0.0, le=0.5)
    cost_weight: float = ranged(1e5, ge=0.0)  #: [1/m^2] of :class:`BoundsCost` (0: no cost term)
    #: [m/s^2] the tray deceleration :class:`BoundsCost` assumes for its stopping points: the braking
    #: tail's at its default friction bound mu 0.2 (a stop of T = 1.5 v / (mu g) covers v T / 2)
    stop_deceleration: float = ranged(0.2 * 9.81 / 1.5, gt=0.0)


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
        self.lo = np.asarray(workspace.lower, dtype=np.float64)
        self.hi = np.asarray(workspace.upper, dtype=np.float64)
        self.floor = cfg.table_height + cfg.table_clearance  #: [m] the lowest a sphere may reach
        self._radii = self.kin.radii.numpy()[: self.n_spheres]

    def excursions(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For knots q (n, nq): (n,) [m] how far the tray origin is outside the workspace box (the box
        itself, without the margin) and (n, S) [m] how far each sphere reaches below the floor (table
        + clearance), 0 where inside."""
        c = self.kin.centers_numpy(np.asarray(q, dtype=np.float64))  # (n, S + 1, 3)
        tray = c[:, -1]
        box = np.max(np.maximum(np.maximum(self.lo - tray, tray - self.hi), 0.0), axis=1)
        depth = np.maximum(self.floor - (c[:, : self.n_spheres, 2] - self._radii), 0.0)  # (n, S)
        return box, depth

    def excess(self, q: np.ndarray) -> np.ndarray:
        """(n,) [m] how far each state of q (n, nq) is beyond the bounds: the tray origin's distance
        outside the box beyond ``box_margin``, or the deepest sphere's reach below the floor beyond
        the tolerance (<= 0: inside). What the braking tail keeps (:class:`~cvmpc_ros.control.braking.BrakingTail`)."""
        box, depth = self.excursions(np.asarray(q, dtype=np.float64))
        return np.maximum(box - self.cfg.box_margin, np.max(depth, axis=1, initial=0.0) - TOLERANCE)

    def reference(self, q: np.ndarray) -> tuple[float, np.ndarray]:
        """The excursions (box [m], depths (S,) [m]) of one state q (nq,): a reference for :meth:`check`."""
        box, depth = self.excursions(np.asarray(q, dtype=np.float64)[None])
        return float(box[0]), depth[0]

    def check(self, q: np.ndarray, times: np.ndarray | None = None,
              ref: tuple[float, np.ndarray] | None = None) -> str:
        """'' when the knots q (n, nq) keep the bounds measured from ``ref`` (:meth:`reference`; None:
        the first knot's), else why not: the first knot that does not, and by how much. ``times`` [s]
        (n,): the knots' times to name."""
        q = np.asarray(q, dtype=np.float64)
        if len(q) == 0:
            return ""
        box, depth = self.excursions(q)
        ref_box, ref_depth = (float(box[0]), depth[0]) if ref is None else ref
        allowed = ref_box + self.cfg.box_margin
        bad_box = box > allowed + 1e-9
        worse = depth - ref_depth  # (n, S) deeper than at the reference
        bad_table = np.any(worse > TOLERANCE, axis=1)
        if not (np.any(bad_box) or np.any(bad_table)):
            return ""
        j = int(np.argmax(bad_box | bad_table))
        at = f"knot {j}" + (f" (+{float(times[j]):.2f} s)" if times is not None else "")
        if bad_box[j]:
            since = f" of the {ref_box * 1e3:.0f} mm where the motion began" if ref_box > 0.0 else ""
            return (f"{at}: the tray would be {box[j] * 1e3:.1f} mm outside the workspace box "
                    f"{list(self.workspace.lower)} .. {list(self.workspace.upper)} m (allowed: box_margin "
                    f"{self.cfg.box_margin * 1e3:.0f} mm{since})")
        s = int(np.argmax(worse[j]))
        return (f"{at}: sphere {self.kin.labels[s]} would come {depth[j, s] * 1e3:.1f} mm too near the "
                f"table (z {self.cfg.table_height:g} m, clearance {self.cfg.table_clearance * 1e3:.0f} mm)")


class BoundsCost:
    """weight * (box excursion of the tray origin^2 + that of its stopping point^2 + depth of the
    lowest tray sphere below the floor^2) per rollout state, each beyond that of the rollout's first
    state: zero inside the box proper (no margin) and above the floor (module docstring)."""

    name: ClassVar[str] = "motion_bounds"
    needs_jacobian: ClassVar[bool] = False

    def __init__(self, bounds: MotionBounds, dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu"):
        dev = torch.device(device)

        def t(x: object) -> torch.Tensor:
            return torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=dtype, device=dev)

        self.weight = bounds.cfg.cost_weight
        self.half_inv_a = 0.5 / bounds.cfg.stop_deceleration
        self.lo, self.hi = t(bounds.lo), t(bounds.hi)
        tray = [s for s in bounds.kin.spheres[: bounds.n_spheres] if s.frame == "tray"]
        self.c = t([s.center for s in tray]).reshape(-1, 3)  # (T, 3) in the tray frame
        self.floor = t([bounds.floor + s.radius for s in tray])  # (T,) the lowest each centre may be

    def __call__(self, traj: RolloutTrajectory) -> torch.Tensor:
        p, R, v = traj.tray.p, traj.tray.R, traj.tray.v  # (N, H, 3), (N, H, 3, 3), (N, H, 3)
        stop = p + v * (norm(v).unsqueeze(-1) * self.half_inv_a)  # (vector_norm: 30x slower here)
        out = torch.relu(self.lo - p) + torch.relu(p - self.hi)  # (N, H, 3) per axis
        ref = out[:, :1]  # the first state's
        out_stop = torch.relu(self.lo - stop) + torch.relu(stop - self.hi)
        cost = torch.relu(out - ref).square().sum(-1) + torch.relu(out_stop - ref).square().sum(-1)
        if self.c.shape[0]:
            # (N, H, T) world z of the tray spheres: one (N H, 3) @ (3, T) product, not N batched ones
            Rz = R[..., 2, :]
            z = p[..., 2:3] + (Rz.reshape(-1, 3) @ self.c.T).reshape(*Rz.shape[:-1], -1)
            depth = torch.relu(self.floor - z)
            cost = cost + torch.relu(depth - depth[:, :1]).amax(-1).square()
        return self.weight * cost


def bounds_costs(bounds: MotionBounds | None, dtype: torch.dtype = torch.float32,
                 device: str | torch.device = "cpu") -> list[BoundsCost]:
    """The cost terms a controller running within ``bounds`` gets: :class:`BoundsCost` where there
    are bounds and their ``cost_weight`` is positive, else none. One rule for the controller node
    and the in-process evaluation, so that both run the same controller."""
    return [BoundsCost(bounds, dtype, device)] if bounds is not None and bounds.cfg.cost_weight > 0.0 else []
