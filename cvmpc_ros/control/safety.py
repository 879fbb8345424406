"""The safety filter every command passes through, whatever controller produced it.

Given the current joint target (q, dq, ddq_prev) and a requested acceleration, it returns the
next target (q', dq', ddq') that respects, in this order: finiteness (a non-finite request is
replaced by a braking command and reported), the jerk limit between consecutive commands, the
acceleration limit, the velocity limit, the velocity from which the arm can still stop before a
position limit, and the position limits themselves. Integration is semi-implicit Euler, the
same as the MPC rollout: dq' = dq + ddq' dt, q' = q + dq' dt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cvmpc_ros.errors import InputError
from cvmpc_ros.robot.config import JointLimits


@dataclass(frozen=True)
class SafetyConfig:
    dt: float = 0.02  #: [s] control period
    position_margin: float = 0.05  #: [rad] inside the URDF position limits
    velocity_fraction: float = 0.95  #: [-] of the datasheet velocity limit
    acceleration_fraction: float = 1.0  #: [-] of the datasheet acceleration limit
    jerk_fraction: float = 1.0  #: [-] of the datasheet jerk limit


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
        self.a_max = np.array(limits.acceleration) * cfg.acceleration_fraction
        self.j_max = np.array(limits.jerk) * cfg.jerk_fraction
        self.ddq_prev = np.zeros_like(self.lo)
        self.last: SafeCommand | None = None

    def reset(self, ddq: np.ndarray | None = None) -> None:
        self.ddq_prev = np.zeros_like(self.lo) if ddq is None else np.asarray(ddq, dtype=np.float64).copy()
        self.last = None

    def brake(self, dq: np.ndarray) -> np.ndarray:
        """(nq,) [rad/s^2] the acceleration that brings dq to zero as fast as the limits allow."""
        return np.clip(-dq / self.cfg.dt, -self.a_max, self.a_max)

    def __call__(self, q: np.ndarray, dq: np.ndarray, ddq_request: np.ndarray) -> SafeCommand:
        dt = self.cfg.dt
        q = np.asarray(q, dtype=np.float64)
        dq = np.asarray(dq, dtype=np.float64)
        req = np.asarray(ddq_request, dtype=np.float64)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            return self._hold("non-finite state")
        reasons: list[str] = []
        rejected = not bool(np.all(np.isfinite(req)))
        if rejected:
            req = self.brake(dq)
            reasons.append("non-finite request replaced by braking")
        # Jerk, then acceleration.
        lo_j = self.ddq_prev - self.j_max * dt
        hi_j = self.ddq_prev + self.j_max * dt
        ddq = np.clip(req, lo_j, hi_j)
        if not np.array_equal(ddq, req):
            reasons.append("jerk")
        a = np.clip(ddq, -self.a_max, self.a_max)
        if not np.array_equal(a, ddq):
            reasons.append("acceleration")
        ddq = a
        dq_new = dq + ddq * dt
        # Velocity, and the velocity from which the arm can still stop before a position limit
        # braking at half the acceleration limit (the other half keeps the bound trackable).
        room_hi = np.maximum(self.hi - q, 0.0)
        room_lo = np.maximum(q - self.lo, 0.0)
        v_hi = np.minimum(self.v_max, np.sqrt(self.a_max * room_hi))
        v_lo = np.minimum(self.v_max, np.sqrt(self.a_max * room_lo))
        dq_c = np.clip(dq_new, -v_lo, v_hi)
        if not np.array_equal(dq_c, dq_new):
            reasons.append("velocity")
            # Never brake harder than the acceleration limit to get there.
            dq_c = dq + np.clip((dq_c - dq) / dt, -self.a_max, self.a_max) * dt
        q_new = q + dq_c * dt
        q_c = np.clip(q_new, self.lo, self.hi)
        if not np.array_equal(q_c, q_new):
            reasons.append("position")
            dq_c = (q_c - q) / dt
        ddq = (dq_c - dq) / dt
        self.ddq_prev = ddq
        self.last = SafeCommand(q=q_c, dq=dq_c, ddq=ddq, clamped=bool(reasons), rejected=rejected,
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
