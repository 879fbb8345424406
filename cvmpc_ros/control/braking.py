"""The braking tail of every rolling trajectory: from a planned knot to rest, gently enough for the object.

Each trajectory the controller sends ends with this tail, so a robot that hears nothing more (a
dead controller, a lost network) stops along a planned, object-safe motion instead of holding
the last point (a hard stop). From the knot (q0, v0, a0) the joint velocity follows, over a
common duration T for all joints, the cubic Hermite curve

    v(s) = v0 h00(s) + a0 T h10(s),     s = t / T in [0, 1],
    h00 = 2 s^3 - 3 s^2 + 1,  h10 = s^3 - 2 s^2 + s,

which starts with the knot's velocity and acceleration and ends at rest with zero acceleration;
the joint positions are its exact integral (a quartic in t), so the knots sampled on the control
grid are exact states that a joint_trajectory_controller's quintic spline reproduces exactly.

T is the shortest of a fixed ladder of durations (whole control periods) for which every sampled
state keeps:

* the joint positions inside the safety filter's range and the velocities inside its bounds (the
  position-dependent ones where the robot has them): with a large start acceleration a0 a long
  stop keeps accelerating before it stops (the velocity overshoots by about a0 T / 7, the position
  travels v0 T / 2 + a0 T^2 / 12), so a long duration is no longer the gentle one;
* the joint acceleration and jerk within ``acceleration_fraction`` / ``jerk_fraction`` of the limits;
* the object on the tray: where the controller has a friction-cone model (the demonstrator), its
  contact forces stay inside the cone (violation 0); otherwise the tray's gravito-inertial
  acceleration at its centre stays within a friction cone of ``mu`` (a conservative bound for
  objects that are not modelled: 0.2 by default, below the cube's 0.3) and the tray's normal
  load stays positive.

Where the controller has motion bounds (the workspace box, the table plane: a callable ``excess``
of the states), the chosen stop must also keep them — no worse than its start: a long, gentle stop
travels v0 T / 2, so near the box's edge the gentlest object-safe stop may leave it; then the
longest shorter one that keeps the bounds is taken — within the hard limits (the safety filter's)
if the braking fractions do not allow one (a harder stop inside the box rather than a soft one
outside) —, the shortest if none does.

Where no duration keeps the braking fractions (a start accelerating harder than they allow), the
durations within the hard limits (the safety filter's) are the candidates. If no duration passes
the object check, the longest that keeps the joint limits is used; if none keeps the positions and
velocities, the shortest that keeps acceleration and jerk (the least travel);
:attr:`BrakingTail.last_feasible` says when a bound was given up.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from cvmpc_ros.control.friction import GRAVITY
from cvmpc_ros.robot.kinematics import TrayState
from cvmpc_ros.yamlio import ranged


@dataclass(frozen=True)
class BrakingConfig:
    """Section ``braking`` of a controller file."""

    acceleration_fraction: float = ranged(0.5, gt=0.0, le=1.0)  #: [-] of the joint acceleration limits
    jerk_fraction: float = ranged(0.5, gt=0.0, le=1.0)  #: [-] of the joint jerk limits
    #: [-] friction bound of the tray check where the controller has no object model; (0, 2]: a
    #: Coulomb coefficient above 2 is beyond any tray and object (rubber on rubber is about 1)
    mu: float = ranged(0.2, gt=0.0, le=2.0)
    max_duration: float = ranged(2.0, gt=0.0, le=10.0)  #: [s] the longest stop tried (>= rollout.dt)


#: [periods] the durations tried (cut at ``max_duration``)
LADDER = (1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 18, 22, 26, 30, 36, 42, 50, 60, 70, 85, 100)


def hermite_stop(q0: np.ndarray, v0: np.ndarray, a0: np.ndarray, duration: float, s: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(q, dq, ddq, jerk), each (len(s), nq), of the stop of the module docstring at fractions s."""
    basis = _hermite_basis(s)
    q, v, a = _hermite_eval(basis, q0, v0, a0, duration)
    T = duration
    j = v0 / T ** 2 * basis[6] + a0 / T * basis[7]
    return q, v, a, j


def _hermite_basis(s: np.ndarray) -> tuple[np.ndarray, ...]:
    """The polynomials in s (len(s), 1) of :func:`hermite_stop` (constants of a grid)."""
    s = np.asarray(s, dtype=np.float64)[:, None]
    s2, s3, s4 = s * s, s ** 3, s ** 4
    return (2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s,  # v
            6 * s2 - 6 * s, 3 * s2 - 4 * s + 1,  # a
            s4 / 2 - s3 + s, s4 / 4 - 2 * s3 / 3 + s2 / 2,  # q
            12 * s - 6, 6 * s - 4)  # jerk


def _hermite_eval(basis: tuple[np.ndarray, ...], q0: np.ndarray, v0: np.ndarray, a0: np.ndarray, T: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, dq, ddq) of :func:`hermite_stop` on the grid of ``basis`` (:func:`_hermite_basis`)."""
    bv0, bv1, ba0, ba1, bq0, bq1 = basis[:6]
    v = v0 * bv0 + a0 * T * bv1
    a = v0 / T * ba0 + a0 * ba1
    q = q0 + T * (v0 * bq0 + a0 * T * bq1)
    return q, v, a


class BrakingTail:
    """Stops from a knot on the control grid (see the module docstring).

    Args:
        cfg: the section ``braking``.
        period: [s] the control grid.
        a_max, j_max: (nq,) [rad/s^2, rad/s^3] the joint limits (before the fractions).
        tray_states: (q, dq, ddq), each (M, nq) -> the tray states (fields (M, ...), float64 torch).
        object_violation: tray states -> (M,) cone violation of the controller's object model,
            or None (the point-mass bound of ``cfg.mu``).
        mu_model: the model's friction coefficient (with ``object_violation``).
        q_lower, q_upper: (nq,) [rad] the position range of every state of the stop (None: unbounded).
        velocity_bounds: q (..., nq) -> (lo, hi) (..., nq) [rad/s] the velocity interval at q
            (None: unbounded); a knot already beyond a bound may not go further out.
        bounds_excess: q (M, nq) -> (M,) [m] how far each state is beyond the motion bounds (<= 0:
            inside; e.g. :meth:`~cvmpc_ros.control.motion_bounds.MotionBounds.excess`), or None.
        a_hard, j_hard: (nq,) [rad/s^2, rad/s^3] the most a stop may ever use: where no duration keeps
            the braking fractions (a start accelerating harder than they allow), and to keep the
            motion bounds (the safety filter's limits; None: ``a_max``, ``j_max``).
    """

    def __init__(self, cfg: BrakingConfig, period: float, a_max: np.ndarray, j_max: np.ndarray,
                 tray_states: Callable[[np.ndarray, np.ndarray, np.ndarray], TrayState],
                 object_violation: Callable[[TrayState], torch.Tensor] | None, mu_model: float | None = None,
                 q_lower: np.ndarray | None = None, q_upper: np.ndarray | None = None,
                 velocity_bounds: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None,
                 bounds_excess: Callable[[np.ndarray], np.ndarray] | None = None,
                 a_hard: np.ndarray | None = None, j_hard: np.ndarray | None = None):
        self.cfg = cfg
        self.period = float(period)
        self.a_lim = np.asarray(a_max, dtype=np.float64) * cfg.acceleration_fraction
        self.j_lim = np.asarray(j_max, dtype=np.float64) * cfg.jerk_fraction
        #: the limits a stop may use where the fractions cannot be kept, or to keep the bounds
        self.a_full = np.asarray(a_max if a_hard is None else a_hard, dtype=np.float64)
        self.j_full = np.asarray(j_max if j_hard is None else j_hard, dtype=np.float64)
        self.tray_states = tray_states
        self.violation = object_violation
        n_max = max(1, round(cfg.max_duration / self.period))
        self.ladder = [n for n in LADDER if n <= n_max] or [n_max]
        self.last_feasible = True  #: whether the last tail met every bound
        #: [-] the friction a stop may use, for the first guess of its duration
        self.mu_bound = float(cfg.mu if mu_model is None else mu_model)
        self._g = np.array([0.0, 0.0, -GRAVITY])
        nq = self.a_lim.shape[0]
        self.q_lo = np.full(nq, -np.inf) if q_lower is None else np.asarray(q_lower, dtype=np.float64)
        self.q_hi = np.full(nq, np.inf) if q_upper is None else np.asarray(q_upper, dtype=np.float64)
        self.velocity_bounds = velocity_bounds or _unbounded
        self.bounds_excess = bounds_excess
        #: (M,) bool, the object check: the model's cone, else the point-mass bound of ``cfg.mu``
        self._unsafe: Callable[[TrayState], torch.Tensor] = self._unsafe_model if object_violation is not None \
            else self._unsafe_point
        self._g_t = torch.as_tensor(self._g)
        # constants of every call: the candidates' durations, the fine grid's and the ends' polynomials
        # (those of hermite_stop), the limits with their rounding allowance
        self._dur = np.asarray(self.ladder, dtype=np.float64)[:, None, None] * self.period  # (C, 1, 1)
        self._dur2 = self._dur ** 2
        fine = tuple(b[None] for b in _hermite_basis(np.linspace(0.0, 1.0, 41)))  # each (1, 41, 1)
        ends = tuple(b[None] for b in _hermite_basis(np.array([0.0, 1.0])))  # each (1, 2, 1)
        self._fv, self._fa, self._fq, self._fj = fine[0:2], fine[2:4], fine[4:6], ends[6:8]
        self._a_tol, self._j_tol = self.a_lim + 1e-9, self.j_lim + 1e-9
        self._a_full_tol, self._j_full_tol = self.a_full + 1e-9, self.j_full + 1e-9
        #: per duration n [periods]: the basis of its knots and mid-knots (s = i / 2n), of its knots (s = i / n)
        self._grid2 = {n: _hermite_basis(np.arange(1, 2 * n + 1) / (2 * n)) for n in self.ladder}
        self._grid1 = {n: tuple(np.ascontiguousarray(b[1::2]) for b in g) for n, g in self._grid2.items()}

    @torch.inference_mode()
    def __call__(self, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The knots after (q0, v0, a0), one per period, the last at rest: (q, dq, ddq), each (n, nq).

        Empty (0, nq) arrays when the knot is already at rest with zero acceleration.
        """
        q0, v0, a0 = (np.asarray(x, dtype=np.float64) for x in (q0, v0, a0))
        nq = q0.shape[0]
        if not np.any(v0) and not np.any(a0):
            e = np.zeros((0, nq))
            return e, e.copy(), e.copy()
        T = self.period
        # joint limits, all candidates at once: the acceleration is quadratic in s (checked on a
        # fine grid), the jerk linear (checked at the ends)
        dur = self._dur  # (C, 1, 1)
        acc = np.abs(v0 / dur * self._fa[0] + a0 * self._fa[1])
        jerk = np.abs(v0 / self._dur2 * self._fj[0] + a0 / dur * self._fj[1])
        ok_dyn = np.all(acc <= self._a_tol, axis=(1, 2)) & np.all(jerk <= self._j_tol, axis=(1, 2))
        # positions and velocities on the same grid, against the filter's range (a knot beyond a
        # bound may stay there but not go further)
        a0_dur = a0 * dur
        vel = v0 * self._fv[0] + a0_dur * self._fv[1]
        pos = q0 + dur * (v0 * self._fq[0] + a0_dur * self._fq[1])
        v_lo, v_hi = self.velocity_bounds(pos)
        ok_arm = (np.all((pos >= np.minimum(self.q_lo, q0) - 1e-9) & (pos <= np.maximum(self.q_hi, q0) + 1e-9),
                         axis=(1, 2))
                  & np.all((vel >= np.minimum(v_lo, v0) - 1e-9) & (vel <= np.maximum(v_hi, v0) + 1e-9), axis=(1, 2)))
        ok = ok_dyn & ok_arm
        # within the hard limits (the safety filter's), not only the braking fractions
        ok_full = ok_arm & (np.all(acc <= self._a_full_tol, axis=(1, 2))
                            & np.all(jerk <= self._j_full_tol, axis=(1, 2)))
        cands = [n for n, good in zip(self.ladder, ok, strict=True) if good]
        # give up the fractions, then acceleration/jerk before positions/velocities; else the least travel
        if not cands:
            cands = ([n for n, good in zip(self.ladder, ok_full, strict=True) if good]
                     or [n for n, good in zip(self.ladder, ok_arm, strict=True) if good]
                     or [next((n for n, good in zip(self.ladder, ok_dyn, strict=True) if good), self.ladder[0])])
        # the stops evaluated in this call, per duration: their knots and mid-knots (q, dq, ddq)
        stops: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

        def stop(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            if n not in stops:
                stops[n] = _hermite_eval(self._grid2[n], q0, v0, a0, n * T)
            return stops[n]

        # the object, at the knots and mid-knots (2n tray states per check): start near the duration
        # a point mass needs (peak deceleration 1.5 |v| / T of the tray speed at the start, at the
        # friction bound), then the shortest safe one with growing strides
        start = self.tray_states(q0[None], v0[None], a0[None])
        speed = float(torch.linalg.vector_norm(start.v[0]))
        t_est = 1.5 * speed / (self.mu_bound * GRAVITY)
        i = max(0, next((m for m, n in enumerate(cands) if n * T >= 0.7 * t_est), len(cands) - 1) - 1)
        chosen, feasible = cands[-1], False
        stride = 1
        while i < len(cands):
            n = cands[i]
            if not np.any(self._unsafe(self.tray_states(*stop(n))).cpu().numpy()):
                chosen, feasible = n, True
                break
            i = len(cands) - 1 if i < len(cands) - 1 and i + stride >= len(cands) else i + stride
            stride *= 2
        if self.bounds_excess is not None:
            # within the hard limits (not only the braking fractions): what a stop may use to keep the
            # motion bounds
            harder = [n for n, good in zip(self.ladder, ok_full, strict=True) if good]
            kept, in_bounds = self._within_bounds(q0, sorted(set(cands) | set(harder)), chosen, stop)
            # a shorter stop than the object check chose gives up the object (and maybe the fractions)
            feasible = feasible and in_bounds and kept == chosen
            chosen = kept
        self.last_feasible = feasible and any(ok)
        if chosen in stops:  # its knots: every other state of the one checked
            q, v, a = (np.ascontiguousarray(x[1::2]) for x in stops[chosen])
        else:
            q, v, a = _hermite_eval(self._grid1[chosen], q0, v0, a0, chosen * T)
        v[-1] = 0.0  # exactly at rest (a JTC rejects a last point with |v| > float32 epsilon)
        a[-1] = 0.0
        return q, v, a

    def _within_bounds(self, q0: np.ndarray, cands: list[int], chosen: int,
                       stop: Callable[[int], tuple[np.ndarray, np.ndarray, np.ndarray]]) -> tuple[int, bool]:
        """``chosen`` if its stop keeps the motion bounds (no further out than q0), else the longest
        shorter candidate that does (a bisection: shorter stops travel less), else the shortest;
        and whether the result keeps them. States checked: the knots and mid-knots (``stop(n)``)."""
        assert self.bounds_excess is not None
        excess = self.bounds_excess
        first = excess(np.concatenate([q0[None], stop(chosen)[0]]))  # q0 and the chosen stop, in one call
        allowed = max(float(first[0]), 0.0) + 1e-9
        if np.all(first[1:] <= allowed):
            return chosen, True

        def keeps(n: int) -> bool:
            return bool(np.all(excess(stop(n)[0]) <= allowed))

        shorter = [n for n in cands if n < chosen]
        lo, hi = 0, len(shorter)  # bisection for the last index that keeps the bounds
        while lo < hi:
            mid = (lo + hi) // 2
            if keeps(shorter[mid]):
                lo = mid + 1
            else:
                hi = mid
        if lo > 0:
            return shorter[lo - 1], True
        return (shorter[0] if shorter else chosen), False

    def _unsafe_model(self, tray: TrayState) -> torch.Tensor:
        """(M,) bool: the object would slip, tip or lift at these tray states (the controller's model)."""
        assert self.violation is not None
        return self.violation(tray) > 1e-9

    def _unsafe_point(self, tray: TrayState) -> torch.Tensor:
        """(M,) bool: a point mass on the tray would slip or lift at these tray states (``cfg.mu``)."""
        g = self._g_t.to(dtype=tray.a.dtype, device=tray.a.device)
        f = tray.a - g  # (M, 3) specific force the tray must apply, world
        n = tray.R[..., :, 2]  # tray normal
        fn = (f * n).sum(-1)
        ft = torch.sqrt(torch.clamp((f * f).sum(-1) - fn * fn, min=0.0))
        return (fn <= 0.0) | (ft > self.cfg.mu * fn)


def _unbounded(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    inf = np.full(np.shape(q), np.inf)
    return -inf, inf
