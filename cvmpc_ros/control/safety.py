"""The safety filter every command passes through, whatever controller produced it.

A command is the next *knot* of the joint trajectory: from the current knot (q, dq, ddq_prev) the
acceleration ramps linearly to the requested ``ddq`` over one period dt (constant jerk), so

    dq' = dq + dt (ddq_prev + ddq) / 2,    q' = q + dt dq + dt^2 (2 ddq_prev + ddq) / 6

(the integration of :mod:`cvmpc_ros.control.rollout`; a joint_trajectory_controller's quintic
between the two knots is exactly this motion). Each limit is an interval for ddq, applied in
this order: finiteness (a non-finite request is replaced by braking and reported), the jerk
limit between knots, the acceleration limit, the velocity limit (the robot profile's
position-dependent one where it has one, the FR3's) and the velocity from which the arm can
still stop before a position limit, and the position limits themselves. Jerk and acceleration
always hold; where the velocity or position interval cannot be met within them, the
command comes as close as they allow and says so in ``reason`` ("velocity" / "position": the
controller loop halts on "position").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cvmpc_ros.errors import InputError
from cvmpc_ros.robot.config import JointLimits
from cvmpc_ros.yamlio import ranged

#: [1/s] near a position limit the velocity is at most this times the room left
APPROACH_GAIN = 5.0


@dataclass(frozen=True)
class SafetyConfig:
    """Section ``safety`` of a controller file. A fraction of a datasheet limit is in (0, 1]: above
    1 exceeds the datasheet, 0 would forbid all motion."""

    dt: float = ranged(0.02, gt=0.0)  #: [s] control period (= the controller's ``rollout.dt``)
    position_margin: float = ranged(0.05, ge=0.0)  #: [rad] inside the URDF position limits (0: at them)
    velocity_fraction: float = ranged(0.95, gt=0.0, le=1.0)  #: [-] of the datasheet velocity limit
    acceleration_fraction: float = ranged(1.0, gt=0.0, le=1.0)  #: [-] of the datasheet acceleration limit
    jerk_fraction: float = ranged(1.0, gt=0.0, le=1.0)  #: [-] of the datasheet jerk limit


@dataclass(frozen=True)
class SafeCommand:
    """One filtered joint target."""

    q: np.ndarray  #: (nq,) [rad]
    dq: np.ndarray  #: (nq,) [rad/s]
    ddq: np.ndarray  #: (nq,) [rad/s^2]
    clamped: bool  #: any limit changed the request
    rejected: bool  #: the request was not finite and was replaced by braking
    reason: str  #: '' or what was limited


class SafetyFilter:
    """Stateful filter over the command stream (it remembers the previous command's acceleration)."""

    def __init__(self, cfg: SafetyConfig, limits: JointLimits, q_lower: np.ndarray, q_upper: np.ndarray):
        self.cfg = cfg
        self.lo = np.asarray(q_lower, dtype=np.float64) + cfg.position_margin
        self.hi = np.asarray(q_upper, dtype=np.float64) - cfg.position_margin
        self.v_max = np.array(limits.velocity) * cfg.velocity_fraction
        #: the position-dependent velocity limit (FR3), scaled by ``velocity_fraction``; None: constant
        self.position_velocity = limits.position_velocity
        self.v_datasheet = np.array(limits.velocity)
        self.a_max = np.array(limits.acceleration) * cfg.acceleration_fraction
        self.j_max = np.array(limits.jerk) * cfg.jerk_fraction
        #: [rad] (nq,) the most a joint travels in one period: where the position-dependent
        #: velocity limit is read ahead of the next knot
        self.lookahead = cfg.dt * self.v_max + 0.5 * cfg.dt * cfg.dt * self.a_max
        self.ddq_prev = np.zeros_like(self.lo)
        self.last: SafeCommand | None = None

    def reset(self, ddq: np.ndarray | None = None) -> None:
        self.ddq_prev = np.zeros_like(self.lo) if ddq is None else np.asarray(ddq, dtype=np.float64).copy()
        self.last = None

    def velocity_bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) [rad/s], each (..., nq): the velocity interval the filter keeps at positions q
        (..., nq) [rad], ``velocity_fraction`` of the datasheet's: the constant limit, or the
        position-dependent one of the profile (FR3) where it has one. (The filter narrows it further
        near its own position margins.)"""
        if self.position_velocity is None:
            hi = np.broadcast_to(self.v_max, np.shape(q)).copy()
            return -hi, hi
        lo, hi = self.position_velocity.bounds(q, self.v_datasheet)
        return lo * self.cfg.velocity_fraction, hi * self.cfg.velocity_fraction

    def brake(self, dq: np.ndarray) -> np.ndarray:
        """(nq,) [rad/s^2] the acceleration that brings dq to zero as fast as the limits allow."""
        return np.clip(-2.0 * dq / self.cfg.dt - self.ddq_prev, -self.a_max, self.a_max)

    def __call__(self, q: np.ndarray, dq: np.ndarray, ddq_request: np.ndarray) -> SafeCommand:
        dt = self.cfg.dt
        q = np.asarray(q, dtype=np.float64)
        dq = np.asarray(dq, dtype=np.float64)
        req = np.asarray(ddq_request, dtype=np.float64)
        a0 = self.ddq_prev
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            return self._hold("non-finite state")
        reasons: list[str] = []
        rejected = not bool(np.all(np.isfinite(req)))
        if rejected:
            req = self.brake(dq)
            reasons.append("non-finite request replaced by braking")
        # The hard interval: jerk, then acceleration (|a0| <= a_max, so it is never empty).
        lo_j, hi_j = a0 - self.j_max * dt, a0 + self.j_max * dt
        lo, hi = np.maximum(lo_j, -self.a_max), np.minimum(hi_j, self.a_max)
        ddq = np.clip(req, lo, hi)
        if np.any((req < lo_j) | (req > hi_j)):
            reasons.append("jerk")
        if np.any((req < -self.a_max) | (req > self.a_max)):
            reasons.append("acceleration")
        # Velocity: |dq'| <= v_max, and the velocity from which the arm can still stop before a
        # position limit braking at half the acceleration limit (the other half keeps the bound
        # trackable) — measured from the next knot, as a knot's acceleration acts through a ramp —
        # and, within the last stretch, a velocity proportional to the room left (a smooth, stable
        # approach that ends at rest on the margin instead of chattering at it).
        q1 = q + dt * dq + dt * dt * a0 / 3.0
        room_hi = np.maximum(self.hi - q1, 0.0)
        room_lo = np.maximum(q1 - self.lo, 0.0)
        v_hi = np.minimum(np.minimum(self.v_max, np.sqrt(self.a_max * room_hi)), APPROACH_GAIN * room_hi)
        v_lo = np.minimum(np.minimum(self.v_max, np.sqrt(self.a_max * room_lo)), APPROACH_GAIN * room_lo)
        if self.position_velocity is not None:
            # The robot's own position-dependent limit B(q) (FR3). The upper bound falls as q rises,
            # so it is taken at the highest position the next knot can reach within the hard
            # interval, and one more period of travel (lookahead) beyond: a knot's acceleration
            # acts through a ramp, so from a knot at B(q' + lookahead) full braking keeps the
            # velocity of the knot after it at most the same while the bound there is at least
            # as high, and B holds at every knot. The lower bound mirrors it.
            b_lo, _ = self.velocity_bounds(q1 + dt * dt * lo / 6.0 - self.lookahead)
            _, b_hi = self.velocity_bounds(q1 + dt * dt * hi / 6.0 + self.lookahead)
            v_hi = np.minimum(v_hi, b_hi)
            v_lo = np.minimum(v_lo, -b_lo)
        # the exact bound of the ramp, 2 (v - dq) / dt - a0, alone lets the knot accelerations swing
        # +-a_max from knot to knot at the bound (a 2-cycle the velocity does not see); the step
        # bound (v - dq) / dt with it damps that: the acceleration settles to zero at the bound
        a_dn = np.maximum(2.0 * (-v_lo - dq) / dt - a0, (-v_lo - dq) / dt)
        a_up = np.minimum(2.0 * (v_hi - dq) / dt - a0, (v_hi - dq) / dt)
        a = np.clip(np.minimum(np.maximum(ddq, a_dn), a_up), lo, hi)
        if not np.array_equal(a, ddq):
            reasons.append("velocity")
        ddq = a
        dq_new = dq + 0.5 * dt * (a0 + ddq)
        q_new = q + dt * dq + dt * dt * (2.0 * a0 + ddq) / 6.0
        if np.any(q_new > self.hi) or np.any(q_new < self.lo):
            reasons.append("position")
        self.ddq_prev = ddq
        self.last = SafeCommand(q=q_new, dq=dq_new, ddq=ddq, clamped=bool(reasons), rejected=rejected,
                                reason=", ".join(reasons))
        return self.last

    def _hold(self, why: str) -> SafeCommand:
        """Never emit a non-finite value: repeat the last good position at rest."""
        if self.last is None:
            raise InputError(f"{why} and no previous command to hold")
        self.ddq_prev = np.zeros_like(self.lo)
        zero = np.zeros_like(self.lo)
        return SafeCommand(q=self.last.q.copy(), dq=zero, ddq=zero, clamped=True, rejected=True,
                           reason=f"{why}: holding the last position")
