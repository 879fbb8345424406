"""Online jerk-limited interpolation of one-point joint commands to the physics rate (ruckig).

The controller sends a target (q, dq, ddq) every control period; the robot's joint controller runs
at 1 kHz. :class:`JointInterpolator` fills the gap the way a trajectory generator on the robot side
would. Each command starts a segment from the current interpolated state (q, dq, ddq) that reaches
the command after the given duration:

* the quintic polynomial that matches position, velocity and acceleration at both ends — exact
  for a smooth command stream (it reproduces any quintic motion, and a sampled smooth one to
  O(T^6)) — when its velocity, acceleration and jerk stay within the joint limits at every
  sample;
* otherwise (a jump, an infeasible command) a time-synchronised ruckig trajectory (all joints
  together) that never exceeds the limits and takes longer where they require it. A ruckig
  trajectory with a prescribed minimum duration is valid but not smooth inside the segment
  (its acceleration swings by several rad/s^2 within a period even for a smooth stream), which
  is why it is the fallback and not the rule.

Between commands it keeps going:

* ``segment`` — on the way to the last command;
* ``coast`` — the command was reached and no new one arrived: the last acceleration is kept for
  ``coast_hold`` (two periods; within the velocity limits) — where a smooth command stream would
  have gone, so a command that arrives a few milliseconds late needs almost no correction — and
  then ramps to zero within the jerk limits, the velocity being held from there;
* ``brake`` — :meth:`brake` was called (commands timed out): a jerk-limited stop to rest, all
  joints together, at ``brake_acceleration_scale`` of the acceleration limits;
* ``hold`` — at rest.

Samples are taken at the *start* of each physics step (the joint controller's target for that
step), so :meth:`advance` returns the states at t, t + h, ..., t + (n - 1) h and moves to t + n h.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, RuckigError, Trajectory

from cvmpc_ros.errors import InputError

HOLD, SEGMENT, COAST, BRAKE = "hold", "segment", "coast", "brake"
CONVENTIONS = ("semi_implicit", "exact")


def velocity_lead(convention: str, period: float) -> float:
    """[s] How a command's velocity relates to the continuous motion, by the sender's convention.

    * ``semi_implicit`` (this package's controllers): the commands come from semi-implicit Euler
      at the control period T, ``dq_k = dq_{k-1} + T ddq_k``, ``q_k = q_{k-1} + T dq_k``. Such a
      ``dq_k`` is the *average* velocity of the period that ends at ``q_k``; the continuous
      constant-acceleration motion through the same positions has the velocity
      ``dq_k + T/2 ddq_k`` there. Taking ``dq_k`` literally, the interpolator has to make up
      ``T^2/2 ddq`` of position inside every period — an acceleration overshoot of about 3x the
      commanded one (measured: 8.3 vs 3.9 rad/s^2 peak, and 3x the slip of the cube).
    * ``exact``: (q, dq, ddq) is the state at the command's time (e.g. sampled from a smooth
      trajectory), taken as it is.

    Raises:
        InputError: another convention name.
    """
    if convention not in CONVENTIONS:
        raise InputError(f"command convention must be one of {', '.join(CONVENTIONS)}, got '{convention}'")
    return 0.5 * period if convention == "semi_implicit" else 0.0


@dataclass(frozen=True)
class InterpolatorLimits:
    """Joint limits the interpolated motion keeps, each (nq,)."""

    velocity: np.ndarray  #: [rad/s]
    acceleration: np.ndarray  #: [rad/s^2]
    jerk: np.ndarray  #: [rad/s^3]


class JointInterpolator:
    """1 kHz jerk-limited joint targets between one-point commands (see module docstring).

    Args:
        limits: velocity, acceleration and jerk limits (nq,) each.
        timestep: [s] sample period (the physics step, 0.001 s).
        brake_acceleration_scale: fraction of the acceleration limits used by :meth:`brake`.
        coast_hold: [s] how long a coast keeps the last acceleration before ramping it to zero.
        velocity_lead: [s] the command convention (see :func:`velocity_lead`): the velocity a
            command means at its time is ``dq + velocity_lead * ddq``.
    """

    def __init__(self, limits: InterpolatorLimits, timestep: float, brake_acceleration_scale: float = 0.5,
                 coast_hold: float = 0.04, velocity_lead: float = 0.0):
        if not timestep > 0.0:
            raise InputError(f"timestep must be > 0, got {timestep}")
        if not 0.0 < brake_acceleration_scale <= 1.0:
            raise InputError(f"brake_acceleration_scale must be in (0, 1], got {brake_acceleration_scale}")
        self.nq = len(limits.velocity)
        self.h = float(timestep)
        self.v_max = np.asarray(limits.velocity, dtype=np.float64)
        self.a_max = np.asarray(limits.acceleration, dtype=np.float64)
        self.j_max = np.asarray(limits.jerk, dtype=np.float64)
        self.a_brake = brake_acceleration_scale * self.a_max
        self.coast_hold = float(coast_hold)  #: [s] a coast keeps the last acceleration this long
        self.velocity_lead = float(velocity_lead)  #: [s] command velocity = dq + velocity_lead * ddq
        self._otg = Ruckig(self.nq)
        self._traj = Trajectory(self.nq)
        self.mode = HOLD
        self.q = np.zeros(self.nq)
        self.dq = np.zeros(self.nq)
        self.ddq = np.zeros(self.nq)
        self._t = 0.0  #: [s] time into the current ruckig trajectory
        self._poly: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  #: quintic samples of the segment
        self._k = 0  #: next quintic sample
        self.n_infeasible = 0  #: commands ruckig could not plan (kept coasting instead)
        self.n_ruckig = 0  #: commands that needed ruckig (the quintic left the limits)

    # ------------------------------------------------------------ modes
    def reset(self, q: np.ndarray) -> None:
        """At rest at q (nq,) [rad]."""
        self.q = np.array(q, dtype=np.float64)
        self.dq = np.zeros(self.nq)
        self.ddq = np.zeros(self.nq)
        self.mode = HOLD

    def _input(self, interface: ControlInterface) -> InputParameter:
        inp = InputParameter(self.nq)
        inp.control_interface = interface
        inp.current_position = self.q.tolist()
        inp.current_velocity = np.clip(self.dq, -self.v_max, self.v_max).tolist()
        inp.current_acceleration = np.clip(self.ddq, -self.a_max, self.a_max).tolist()
        inp.max_velocity = self.v_max.tolist()
        inp.max_acceleration = self.a_max.tolist()
        inp.max_jerk = self.j_max.tolist()
        return inp

    def _plan(self, inp: InputParameter, mode: str) -> bool:
        try:
            res = self._otg.calculate(inp, self._traj)
        except RuckigError:  # an input it refuses (e.g. a target state that must exceed a limit)
            return False
        if res not in (Result.Working, Result.Finished):
            return False
        self.mode, self._t, self._poly = mode, 0.0, None
        return True

    def _quintic(self, q1: np.ndarray, dq1: np.ndarray, ddq1: np.ndarray, duration: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Samples (n + 1, nq) at 0, h, ..., n h = duration of the quintic from the current state to
        (q1, dq1, ddq1), or None if the duration is not a whole number of steps or a limit is exceeded."""
        n = round(duration / self.h)
        if n < 1 or abs(n * self.h - duration) > 1e-9:
            return None
        T = n * self.h
        q0, v0, a0 = self.q, self.dq, self.ddq
        # q(t) = q0 + v0 t + a0 t^2 / 2 + c3 t^3 + c4 t^4 + c5 t^5 matching (q1, dq1, ddq1) at T
        d0 = q1 - (q0 + v0 * T + 0.5 * a0 * T**2)
        d1 = dq1 - (v0 + a0 * T)
        d2 = ddq1 - a0
        c3 = (10.0 * d0 - 4.0 * d1 * T + 0.5 * d2 * T**2) / T**3
        c4 = (-15.0 * d0 + 7.0 * d1 * T - d2 * T**2) / T**4
        c5 = (6.0 * d0 - 3.0 * d1 * T + 0.5 * d2 * T**2) / T**5
        t = (np.arange(n + 1) * self.h)[:, None]
        q = q0 + t * (v0 + t * (0.5 * a0 + t * (c3 + t * (c4 + t * c5))))
        v = v0 + t * (a0 + t * (3.0 * c3 + t * (4.0 * c4 + t * 5.0 * c5)))
        a = a0 + t * (6.0 * c3 + t * (12.0 * c4 + t * 20.0 * c5))
        j = 6.0 * c3 + t * (24.0 * c4 + t * 60.0 * c5)
        ok = (np.all(np.abs(v) <= self.v_max) and np.all(np.abs(a) <= self.a_max)
              and np.all(np.abs(j) <= self.j_max))
        return (q, v, a) if ok else None

    def command(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, duration: float) -> bool:
        """Head for the command (q, dq, ddq), reaching it in ``duration`` [s] or, where the limits
        need longer, as soon as they allow. Target velocity and acceleration beyond the limits are
        clipped to them. Returns False (and keeps the current motion) if no trajectory exists."""
        q, dq, ddq = (np.asarray(x, dtype=np.float64) for x in (q, dq, ddq))
        dq = dq + self.velocity_lead * ddq
        poly = self._quintic(q, dq, ddq, duration)
        if poly is not None:
            self.mode, self._poly, self._k = SEGMENT, poly, 1
            return True
        self.n_ruckig += 1
        inp = self._input(ControlInterface.Position)
        inp.target_position = np.asarray(q, dtype=np.float64).tolist()
        inp.target_velocity = np.clip(dq, -self.v_max, self.v_max).tolist()
        inp.target_acceleration = np.clip(ddq, -self.a_max, self.a_max).tolist()
        inp.minimum_duration = max(float(duration), 0.0)
        if self._plan(inp, SEGMENT):
            return True
        self.n_infeasible += 1
        return False

    def coast(self) -> None:
        """No new command: keep the last acceleration for ``coast_hold`` (the command stream's
        best guess of where the next command goes — a late command then needs no correction),
        within the velocity limits; then ramp the acceleration to zero (jerk-limited) and hold
        the velocity reached."""
        if self.mode in (COAST, HOLD, BRAKE):
            return
        n = round(self.coast_hold / self.h)
        if n >= 1 and np.any(self.ddq != 0.0):
            t = (np.arange(n + 1) * self.h)[:, None]
            v = self.dq + t * self.ddq
            ok = np.all(np.abs(v) <= self.v_max, axis=1)
            m = int(np.argmin(ok)) if not ok.all() else n + 1  # samples within the limits
            if m >= 2:
                q = self.q + t[:m] * self.dq + 0.5 * t[:m] ** 2 * self.ddq
                self.mode, self._poly, self._k = COAST, (q, v[:m], np.broadcast_to(self.ddq, q.shape)), 1
                return
        self._ramp()

    def _ramp(self) -> None:
        inp = self._input(ControlInterface.Velocity)
        inp.target_velocity = np.clip(self.dq, -self.v_max, self.v_max).tolist()
        inp.target_acceleration = [0.0] * self.nq
        if not self._plan(inp, COAST):
            self.ddq = np.zeros(self.nq)
            self.mode, self._t = COAST, float("inf")

    def brake(self) -> None:
        """Stop: velocity to zero at the brake acceleration, jerk-limited, all joints together."""
        if self.mode in (BRAKE, HOLD):
            return
        inp = self._input(ControlInterface.Velocity)
        inp.max_acceleration = self.a_brake.tolist()
        inp.current_acceleration = np.clip(self.ddq, -self.a_brake, self.a_brake).tolist()
        inp.target_velocity = [0.0] * self.nq
        inp.target_acceleration = [0.0] * self.nq
        if not self._plan(inp, BRAKE):  # cannot happen for a velocity target of zero; be safe anyway
            self.reset(self.q)

    # ------------------------------------------------------------ sampling
    def advance(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The targets of the next n physics steps: (n, nq) q, dq, ddq sampled at t, ..., t + (n-1) h."""
        q = np.empty((n, self.nq))
        dq = np.empty((n, self.nq))
        ddq = np.empty((n, self.nq))
        for k in range(n):
            q[k], dq[k], ddq[k] = self.q, self.dq, self.ddq
            self._step()
        return q, dq, ddq

    def _step(self) -> None:
        h = self.h
        if self.mode == HOLD:
            return
        if self._poly is not None:  # a quintic segment: its precomputed samples, then coast
            pq, pv, pa = self._poly
            k = self._k
            self.q, self.dq, self.ddq = pq[k], pv[k], pa[k]
            if k + 1 < pq.shape[0]:
                self._k = k + 1
            else:  # a segment's end: coast; a coast's held acceleration: ramp it to zero
                self._poly = None
                if self.mode == SEGMENT:
                    self.coast()
                else:
                    self._ramp()
            return
        self._t += h
        if self._t <= self._traj.duration:
            p, v, a = self._traj.at_time(self._t)
            self.q, self.dq, self.ddq = np.asarray(p), np.asarray(v), np.asarray(a)
            return
        if self.mode == SEGMENT:  # reached the command: its end state, then coast from there
            over = self._t - self._traj.duration
            p, v, a = self._traj.at_time(self._traj.duration)
            self.q, self.dq, self.ddq = np.asarray(p), np.asarray(v), np.asarray(a)
            self.coast()
            self._advance_by(over)
        elif self.mode == BRAKE:
            p, _, _ = self._traj.at_time(self._traj.duration)
            self.reset(np.asarray(p))
        else:  # COAST after its acceleration ramp: constant velocity
            self.q = self.q + h * self.dq
            self.ddq = np.zeros(self.nq)

    def _advance_by(self, dt: float) -> None:
        """Move ``dt`` (< one step) into the freshly planned coast. A coast that keeps the
        acceleration is sampled on the step grid from the segment's end (at most ``dt`` late);
        only a ruckig coast is evaluated at ``dt`` (``_traj`` is then the coast's, not the
        segment's)."""
        if self._poly is not None:
            return
        if self.mode != COAST or not np.isfinite(self._t):
            self.q = self.q + dt * self.dq
            return
        self._t = dt
        if dt <= self._traj.duration:
            p, v, a = self._traj.at_time(dt)
            self.q, self.dq, self.ddq = np.asarray(p), np.asarray(v), np.asarray(a)
        else:
            self.q = self.q + dt * self.dq
            self.ddq = np.zeros(self.nq)
