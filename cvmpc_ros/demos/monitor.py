"""An episode's outcome from what the demonstrator observes (no ROS).

In simulation the demonstrator watches the ground truth: the tray pose (``/sim/tray_pose``) and the
object's displacement (``/sim/slip``). On the real robot there is no ground truth: the tray comes
from forward kinematics of the measured joint states (:mod:`cvmpc_ros.demos.operator`) and a slip
only from the operator's mark. :class:`EpisodeMonitor` takes either and decides the outcome by the
episode judge of the evaluation (:mod:`cvmpc_ros.evaluation.metrics`: its thresholds, the at-rest
streak :class:`~cvmpc_ros.evaluation.metrics.Settling`, the slip failure
:func:`~cvmpc_ros.evaluation.metrics.failure_of`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cvmpc_ros.evaluation import metrics
from cvmpc_ros.evaluation.metrics import GOAL_TOLERANCE, REST_TOLERANCE, SLIP_LIMIT, Settling, failure_of

REACHED, SLIP = metrics.REACHED, metrics.SLIP  #: the judge's words
TIMEOUT, STALLED = "timeout", "stalled"
HALTED, REJECTED = "halted", "rejected"  #: the controller reported halted-* / rejected-goal


def tray_speed(dt: float, p0: np.ndarray, q0: np.ndarray, p1: np.ndarray, q1: np.ndarray) -> float:
    """||[v; w]|| between two poses ``dt`` seconds apart (quaternions w-x-y-z)."""
    v = float(np.linalg.norm(np.asarray(p1) - np.asarray(p0))) / dt
    w = 2.0 * math.acos(min(1.0, abs(float(np.dot(q1, q0))))) / dt
    return math.hypot(v, w)


@dataclass
class EpisodeMonitor:
    """Decides an episode's outcome from tray states, slip readings and marks (no ROS).

    Feed :meth:`on_tray` (stamp [s], position, quaternion w-x-y-z: the speed from consecutive
    poses) or :meth:`on_tray_state` (stamp, position, the measured ||[v; w]||), :meth:`on_slip`
    (ground truth [m]), :meth:`on_mark` (an operator saw a slip) and :meth:`on_controller` (the
    controller's diagnostics status); ``outcome`` becomes REACHED, SLIP, TIMEOUT, HALTED (the
    controller halted after it started moving: a lockstep simulation then waits for ever) or
    REJECTED (it rejected the goal). An operator's mark still turns a REACHED or TIMEOUT episode
    into SLIP until :meth:`close` (a human reacts late).

    The judge is fed the tray states it is given, one per stamp: a period of the at-rest streak is
    one tray state (``settle_steps`` of them; the time is the streak's first stamp), the speed that
    of the state (measured) or between consecutive poses (ground truth); the slip is the newest
    ground-truth reading (once armed).
    """

    goal: np.ndarray
    goal_tolerance: float = GOAL_TOLERANCE  #: [m]
    rest_tolerance: float = REST_TOLERANCE  #: [-] ||[v; w]|| (m/s, rad/s)
    slip_limit: float = SLIP_LIMIT  #: [m]
    time_limit: float = 8.0  #: [s] on the stamps
    settle_steps: int = 5  #: consecutive states at the goal and at rest

    def __post_init__(self) -> None:
        self.goal = np.asarray(self.goal, dtype=np.float64)
        self.outcome = ""
        self.t0: float | None = None
        self.t_last = 0.0
        self.settling = Settling(self.settle_steps, self.goal_tolerance, self.rest_tolerance)  #: the at-rest streak
        self.dist = math.inf
        self.slip_max = 0.0
        self.n_poses = 0
        self.marked = False  #: the outcome SLIP came from an operator's mark
        self.closed = False
        self._prev: tuple[float, np.ndarray, np.ndarray] | None = None
        self._armed = False  # slip counts once a reading below the limit (the reset state) came
        self._moving = False  # the controller reported 'moving' for this goal
        self.reason = ""  #: the controller's reason for HALTED / REJECTED

    @property
    def at_rest(self) -> int:
        """Tray states in the current at-rest streak."""
        return self.settling.at_rest

    @property
    def reached_at(self) -> float | None:
        """[s] stamp of the streak's first tray state (None: no streak)."""
        return self.settling.reached_at

    @property
    def elapsed(self) -> float:
        """[s] stamp time since the first state."""
        return 0.0 if self.t0 is None else self.t_last - self.t0

    def on_slip(self, slip: float) -> None:
        if self.outcome:
            return
        if not self._armed:  # a late reading from before the reset must not end the new episode
            if failure_of(float(slip), slip_limit=self.slip_limit):
                return
            self._armed = True
        self.slip_max = max(self.slip_max, float(slip))
        if failure_of(self.slip_max, slip_limit=self.slip_limit):
            self.outcome = SLIP

    def on_mark(self) -> bool:
        """The operator marked a slip: the outcome is SLIP (unless closed or marked already)."""
        if self.closed or self.marked:
            return False
        self.outcome, self.marked = SLIP, True
        return True

    def close(self) -> None:
        """No more marks: the episode is being stopped."""
        self.closed = True

    def on_controller(self, status: str, reason: str = "") -> None:
        if self.outcome:
            return
        if status == "moving":
            self._moving = True
        elif status.startswith("halted") and self._moving:
            self.outcome, self.reason = HALTED, f"{status}: {reason}" if reason else status
        elif status == "rejected-goal":
            self.outcome, self.reason = REJECTED, reason

    def on_tray(self, t: float, p: np.ndarray, quat: np.ndarray) -> None:
        """A tray pose; the speed is taken from the previous one (a repeated stamp tells nothing)."""
        if self.outcome:  # decided: keep the numbers of that moment
            return
        p = np.asarray(p, dtype=np.float64)
        quat = np.asarray(quat, dtype=np.float64)
        prev = self._prev
        if prev is not None and t - prev[0] <= 1e-9:  # a republished state (lockstep idle)
            self._start(t, p)
            return
        self._prev = (t, p, quat)
        speed = None if prev is None else tray_speed(t - prev[0], prev[1], prev[2], p, quat)
        self._judge(t, p, speed)

    def on_tray_state(self, t: float, p: np.ndarray, speed: float) -> None:
        """A tray position with its measured ||[v; w]|| (forward kinematics of a joint state)."""
        if self.outcome:
            return
        if self.t0 is not None and t <= self.t_last + 1e-9:
            return  # not newer than the last one
        self._judge(t, np.asarray(p, dtype=np.float64), float(speed))

    def _start(self, t: float, p: np.ndarray) -> None:
        if self.t0 is None:
            self.t0 = t
        self.t_last = max(self.t_last, t)
        self.dist = float(np.linalg.norm(p - self.goal))

    def _judge(self, t: float, p: np.ndarray, speed: float | None) -> None:
        self._start(t, p)
        if speed is None:
            return  # the first pose: no speed yet
        self.n_poses += 1
        if self.settling.update(self.dist, speed, t):
            self.outcome = REACHED
            return
        if self.elapsed >= self.time_limit:
            self.outcome = TIMEOUT

    @property
    def time_s(self) -> float:
        """[s] when the goal was reached (since the first state), else the elapsed time."""
        if self.outcome == REACHED and self.reached_at is not None and self.t0 is not None:
            return self.reached_at - self.t0
        return self.elapsed
