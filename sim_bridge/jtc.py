"""The robot side of the command path: a ROS 2 Jazzy ``joint_trajectory_controller`` (JTC), emulated.

On the real arm (franka_ros2) the commands go to a stock JTC; the simulator executes them through
:class:`TrajectoryExecutor`, which reproduces what that controller does with them (ros2_controllers,
jazzy branch: ``JointTrajectoryController::update`` / ``validate_trajectory_msg`` and
``Trajectory::sample``), ROS-free:

* :func:`validate` — every check of ``validate_trajectory_msg`` in JTC's order with JTC's log text
  as the reason, then two of ours that a real JTC does not make (non-finite values, duplicate
  joint names). Joint names in any order are accepted and reordered to the configured order.
* :class:`TrajectoryExecutor` — a received trajectory replaces the running one at the next
  update. On its first sample the "point before" it is set: with
  ``interpolate_from_desired_state`` the last commanded state (JTC's ``command_next_``: the
  sample at the previous update time + update period) stamped with the previous update time
  (``last_commanded_time_``), otherwise the measured state. A zero stamp starts the trajectory at
  its first sample. Before the first point the spline runs from the point before to the first
  point; splines are linear / cubic / quintic by what both ends carry; after the last point it is
  held. After activation (:meth:`TrajectoryExecutor.reset`) the controller holds a position at
  rest. With ``cmd_timeout`` > 0, once the last point is ``cmd_timeout`` past, the *measured*
  position is held at rest (``set_hold_position``).

JTC parameters modelled (JTC defaults in brackets): ``joints``; the controller manager's update
period [our 1 kHz]; ``interpolate_from_desired_state`` [false; ours true: a new trajectory then
starts from the commanded, not the measured, state]; ``allow_nonzero_velocity_at_trajectory_end``
[false]; ``cmd_timeout`` [0.0 = off].
Fixed at their defaults: ``allow_partial_joints_goal`` false, ``allow_integration_in_goal_trajectories``
false, ``interpolation_method`` splines, speed scaling 1, no path / goal tolerances (so every
sample is commanded), no angle wrap-around, a command interface without ``effort`` (so effort
fields are rejected; a JTC with an effort command interface, as franka_ros2's
``fr3_arm_controller``, accepts them), hold without deceleration (``set_hold_position``).

The executor must be updated once per update period, as the controller manager does: the point
before a new trajectory is stamped with the time of the previous :meth:`TrajectoryExecutor.update`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cvmpc_ros.control.joint_trajectory import JointTrajectory, RawTrajectory, Spline
from cvmpc_ros.errors import InputError

__all__ = ["ExecutorStats", "JtcConfig", "OnClock", "TrajectoryExecutor", "TrajectoryRejected", "validate"]

FLOAT32_EPS = float(np.finfo(np.float32).eps)  #: JTC's tolerance on the last point's velocity


class TrajectoryRejected(InputError):
    """A trajectory the JTC would drop; ``reason`` is JTC's own log text for it (or ours for the
    two checks JTC does not make)."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(f"trajectory rejected: {reason}")


@dataclass(frozen=True)
class JtcConfig:
    """The JTC parameters :class:`TrajectoryExecutor` models."""

    joint_names: tuple[str, ...]
    update_period: float = 0.001  #: [s] controller_manager update period
    interpolate_from_desired_state: bool = True  #: JTC parameter (our default: true)
    allow_nonzero_velocity_at_trajectory_end: bool = False
    cmd_timeout: float = 0.0  #: [s] 0 = off (JTC default)

    def __post_init__(self) -> None:
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        if not self.joint_names or len(set(self.joint_names)) != len(self.joint_names):
            raise InputError(f"JtcConfig: joint names must be non-empty and unique, got {self.joint_names}")
        if not (math.isfinite(self.update_period) and self.update_period > 0.0):
            raise InputError(f"JtcConfig: update_period must be > 0, got {self.update_period}")
        if not (math.isfinite(self.cmd_timeout) and self.cmd_timeout >= 0.0):
            raise InputError(f"JtcConfig: cmd_timeout must be >= 0, got {self.cmd_timeout}")


def validate(raw: RawTrajectory, cfg: JtcConfig, now: float) -> JointTrajectory:
    """Check ``raw`` as JTC's ``validate_trajectory_msg`` (jazzy) does at time ``now`` and return it
    in the configured joint order.

    JTC's checks, in its order: all controller joints named (count), joint names present, points
    present, every name a controller joint, last point at rest (|v| <= float32 eps, unless
    ``allow_nonzero_velocity_at_trajectory_end``), a non-zero stamp not ending before ``now``,
    then per point: ``time_from_start`` strictly increasing, positions sized as the joint names
    (velocities / accelerations too unless empty), no effort. Then ours, which a real JTC does not
    check: all values finite, no joint named twice.

    Raises:
        TrajectoryRejected: the first failing check, ``reason`` its log text.
    """
    names = raw.joint_names
    dof = len(cfg.joint_names)
    pts = raw.points
    if len(names) != dof:
        raise TrajectoryRejected("Joints on incoming trajectory don't match the controller joints.")
    if not names:  # only reachable with partial goals (not modelled), kept for JTC's order
        raise TrajectoryRejected("Empty joint names on incoming trajectory.")
    if not pts:
        raise TrajectoryRejected("Empty trajectory received.")
    known = set(cfg.joint_names)
    for n in names:
        if n not in known:
            raise TrajectoryRejected(f"Incoming joint {n} doesn't match the controller's joints.")
    if not cfg.allow_nonzero_velocity_at_trajectory_end:
        for i, v in enumerate(pts[-1].velocities):
            if abs(v) > FLOAT32_EPS:
                jn = names[i] if i < len(names) else f"#{i}"  # JTC: out_of_range exception here
                raise TrajectoryRejected(f"Velocity of last trajectory point of joint {jn} is not zero: {v:.15f}")
    if raw.stamp != 0.0:
        end = raw.stamp + pts[-1].time_from_start
        if end < now:
            raise TrajectoryRejected(f"Received trajectory with non-zero start time ({raw.stamp:f}) "
                                     f"that ends in the past ({end:f})")
    prev = 0.0
    for i, p in enumerate(pts):
        if i > 0 and p.time_from_start <= prev:
            raise TrajectoryRejected(f"Time between points {i - 1} and {i} is not strictly increasing, "
                                     f"it is {prev:f} and {p.time_from_start:f} respectively")
        prev = p.time_from_start
        for fname, vals, allow_empty in (("positions", p.positions, False), ("velocities", p.velocities, True),
                                          ("accelerations", p.accelerations, True)):
            if not (allow_empty and len(vals) == 0) and len(vals) != len(names):
                raise TrajectoryRejected(f"Mismatch between joint_names size ({len(names)}) and {fname} "
                                         f"({len(vals)}) at point #{i}.")
        if len(p.effort) != 0:
            raise TrajectoryRejected("Trajectories with effort fields are only supported for controllers "
                                     "using the 'effort' command interface.")
    # ---- ours (a real JTC does not check these)
    if not math.isfinite(raw.stamp):
        raise TrajectoryRejected(f"Non-finite header stamp ({raw.stamp}).")
    for i, p in enumerate(pts):
        for fname, vals in (("time_from_start", (p.time_from_start,)), ("positions", p.positions),
                            ("velocities", p.velocities), ("accelerations", p.accelerations)):
            if not all(math.isfinite(x) for x in vals):
                raise TrajectoryRejected(f"Non-finite {fname} at point #{i}.")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise TrajectoryRejected(f"Duplicate joint name(s) {', '.join(dup)} on incoming trajectory.")
    # ---- reorder to the controller's joints
    idx = [names.index(n) for n in cfg.joint_names]
    m = len(pts)
    pos = np.array([p.positions for p in pts], dtype=np.float64)[:, idx]
    hv = np.array([len(p.velocities) > 0 for p in pts], dtype=bool)
    ha = np.array([len(p.accelerations) > 0 for p in pts], dtype=bool)
    vel = np.zeros((m, dof))
    acc = np.zeros((m, dof))
    for i, p in enumerate(pts):
        if hv[i]:
            vel[i] = np.asarray(p.velocities, dtype=np.float64)[idx]
        if ha[i]:
            acc[i] = np.asarray(p.accelerations, dtype=np.float64)[idx]
    return JointTrajectory(stamp=float(raw.stamp), times=np.array([p.time_from_start for p in pts], dtype=np.float64),
                           positions=pos, velocities=vel, accelerations=acc, has_velocity=hv, has_acceleration=ha)


@dataclass
class ExecutorStats:
    """Counters of a :class:`TrajectoryExecutor`."""

    received: int = 0  #: trajectories accepted by :meth:`TrajectoryExecutor.receive`
    rejected: int = 0  #: trajectories :func:`validate` rejected
    #: received trajectories cut short by a newer one: dropped while still pending (never executed)
    #: or replaced before reaching their last point
    replaced: int = 0
    timeouts: int = 0  #: cmd_timeout expiries (the measured position was held)
    last_rejection: str = ""  #: reason of the last rejection
    ignored: int = 0  #: valid trajectories from before ``not_before`` (a simulator's reset)
    #: [s] the least time a stamped trajectory had left at its receipt (its end, stamp + last
    #: time_from_start, minus the receipt time; negative ones are rejected); inf before the first
    min_time_left: float = math.inf


def _hold(q: np.ndarray) -> JointTrajectory:
    """JTC's hold message: one point at time_from_start 0, positions only, stamp 0."""
    return JointTrajectory(stamp=0.0, times=np.zeros(1), positions=np.asarray(q, dtype=np.float64)[None].copy(),
                           velocities=np.zeros((1, q.size)), accelerations=np.zeros((1, q.size)),
                           has_velocity=np.zeros(1, dtype=bool), has_acceleration=np.zeros(1, dtype=bool))


@dataclass
class _Active:
    traj: JointTrajectory
    received: bool  # a received trajectory (not a hold)
    spline: Spline | None = None  # set on the first sample


class TrajectoryExecutor:
    """One JTC, updated at ``cfg.update_period`` by :meth:`update` (or :meth:`run`).

    ``desired`` is JTC's ``state_desired_`` of the last update (the trajectory at the update's
    time), which :meth:`update` returns; the last ``command_next_`` (the trajectory one update
    period later) is kept for the point-before rule.
    """

    def __init__(self, cfg: JtcConfig):
        self.cfg = cfg
        self.nq = len(cfg.joint_names)
        self.stats = ExecutorStats()
        zero = np.zeros(self.nq)
        self.desired: tuple[np.ndarray, np.ndarray, np.ndarray] = (zero, zero, zero)
        self._pending: _Active | None = None
        self._current: _Active | None = None
        self._last_cmd: tuple[np.ndarray, np.ndarray | None, np.ndarray | None] = (zero, zero, None)
        self._last_cmd_time: float | None = None  # JTC's last_commanded_time_ (None: zero)
        self._holding = True  # JTC's rt_is_holding_
        self._active = False

    # ------------------------------------------------------------ state
    @property
    def holding(self) -> bool:
        """True while holding a position (after activation or a timeout) until a trajectory arrives."""
        return self._holding

    @property
    def trajectory(self) -> JointTrajectory | None:
        """The trajectory being executed (the hold message while holding)."""
        return None if self._current is None else self._current.traj

    def _activate(self, q: np.ndarray, dq: np.ndarray) -> None:
        # JTC on_activate: last commanded state = measured (no accelerations), last commanded time
        # zero, a hold of the current position pending, holding.
        self._last_cmd = (q.copy(), dq.copy(), None)
        self._last_cmd_time = None
        self._current = None
        self._pending = _Active(_hold(q), received=False)
        self._holding = True
        self._active = True

    def reset(self, q: np.ndarray, t: float) -> None:
        """Activate at rest holding ``q`` at time ``t`` (one update at t); nothing pending."""
        q = self._vec(q, "q")
        self._activate(q, np.zeros(self.nq))
        self.update(t, q, np.zeros(self.nq))

    def receive(self, raw: RawTrajectory | JointTrajectory, now: float, not_before: float | None = None) -> bool:
        """Validate at ``now`` and keep as the new trajectory, taken at the next update (JTC replaces
        the running one on arrival).

        ``not_before`` (not a JTC rule; a simulator's reset): a valid stamped trajectory whose first
        point lies before it was computed for the robot before it was moved, and is ignored
        (counted in ``stats.ignored``; returns False). It is not checked against ``now``: the clock
        jumped at the reset (by up to ``sim_bridge.bridge.RESET_CLOCK_GRID``), so it usually ends
        before ``now`` — not a fault of its sender.

        Raises:
            TrajectoryRejected: JTC would drop it; nothing changes but ``stats``.
        """
        if isinstance(raw, JointTrajectory):
            raw = raw.to_raw(self.cfg.joint_names)
        pts = raw.points
        before_reset = (not_before is not None and raw.stamp != 0.0 and len(pts) > 0
                        and raw.stamp + pts[0].time_from_start < not_before)
        try:
            traj = validate(raw, self.cfg, -math.inf if before_reset else now)
        except TrajectoryRejected as e:
            self.stats.rejected += 1
            self.stats.last_rejection = e.reason
            raise
        if before_reset:
            self.stats.ignored += 1
            return False
        self.stats.received += 1
        if traj.stamp != 0.0:
            self.stats.min_time_left = min(self.stats.min_time_left, traj.stamp + float(traj.times[-1]) - now)
        if self._pending is not None and self._pending.received:
            self.stats.replaced += 1
        self._pending = _Active(traj, received=True)
        self._holding = False
        return True

    # ------------------------------------------------------------ updates
    def _vec(self, v: np.ndarray, name: str) -> np.ndarray:
        a = np.asarray(v, dtype=np.float64)
        if a.shape != (self.nq,):
            raise InputError(f"TrajectoryExecutor: {name} must have shape ({self.nq},), got {a.shape}")
        return a

    def _take(self, t: float, q_meas: np.ndarray, dq_meas: np.ndarray) -> Spline:
        """The current trajectory's spline; on its first sample, set the point before it."""
        cur = self._current
        assert cur is not None
        if cur.spline is not None:
            return cur.spline
        if self.cfg.interpolate_from_desired_state:
            if self._last_cmd_time is None:
                self._last_cmd_time = t
            # JTC's point before: command_next_ of the previous update (the trajectory at
            # t_prev + update_period) stamped with t_prev = last_commanded_time_. This one-update
            # offset is the real JTC's behaviour: the spline starts one period "ahead".
            q_b, dq_b, ddq_b = self._last_cmd
            before = (self._last_cmd_time, q_b, dq_b, ddq_b)
        else:
            # measured state: velocities measured, no accelerations (zeros if the first point has them)
            before = (t, self._vec(q_meas, "q_meas"), self._vec(dq_meas, "dq_meas"), None)
        start = t if cur.traj.stamp == 0.0 else cur.traj.stamp
        cur.spline = Spline(cur.traj, start, before)
        return cur.spline

    def _switch(self, t: float) -> None:
        pend = self._pending
        if pend is None:
            return
        old = self._current
        if (pend.received and old is not None and old.received
                and (old.spline is None or t < old.spline.end_time)):
            self.stats.replaced += 1
        self._current = pend
        self._pending = None

    def _timeout_due(self, spline: Spline, t: float) -> bool:
        # JTC: past the last point (for the command_next_ sample), not holding, timeout configured,
        # and the time since the last point exceeds it
        return (not self._holding and self.cfg.cmd_timeout > 0.0
                and t + self.cfg.update_period >= spline.end_time and t - spline.end_time > self.cfg.cmd_timeout)

    def update(self, t: float, q_meas: np.ndarray, dq_meas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One JTC update at time ``t`` with the measured state; returns the desired (q, dq, ddq).

        Takes a pending trajectory, sets the point before it on its first sample, samples the
        trajectory at t (desired) and t + update period (the next command, kept), holds the last
        point after the end and the measured position after a command timeout.
        """
        t = float(t)
        if not self._active:
            self._activate(self._vec(q_meas, "q_meas"), self._vec(dq_meas, "dq_meas"))
        self._switch(t)
        spline = self._take(t, q_meas, dq_meas)
        dt = self.cfg.update_period
        tn = t + dt
        js = np.array([spline.segment(t), spline.segment(tn)])
        r = spline.evaluate_at(js, np.array([t, tn]))
        if self._timeout_due(spline, t):
            self._on_timeout(q_meas)
        self.desired = (r[0, 0], r[0, 1], r[0, 2])
        self._last_cmd = (r[1, 0], r[1, 1], r[1, 2])
        self._last_cmd_time = t
        return self.desired

    def _on_timeout(self, q_meas: np.ndarray) -> None:
        # set_hold_position(): hold the measured position, taken at the next update
        self.stats.timeouts += 1
        self._pending = _Active(_hold(self._vec(q_meas, "q_meas").copy()), received=False)
        self._holding = True

    def run(self, t0: float, n: int, q_meas: np.ndarray,
            dq_meas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """n updates at t0 + j * update_period (the measured state given is used for all of them);
        returns the desired (q, dq, ddq), each (n, nq). Equal to n :meth:`update` calls; vectorised
        when no pending trajectory or timeout falls inside."""
        n = int(n)
        out = np.empty((n, 3, self.nq))
        if n <= 0:
            return out[:, 0], out[:, 1], out[:, 2]
        dt = self.cfg.update_period
        out[0] = np.stack(self.update(t0, q_meas, dq_meas))
        if n > 1:
            ts = t0 + np.arange(1, n, dtype=np.float64) * dt
            assert self._current is not None and self._current.spline is not None
            spline = self._current.spline
            if self._pending is not None or (self._timeout_due(spline, float(ts[-1]))):
                for j in range(1, n):
                    out[j] = np.stack(self.update(float(ts[j - 1]), q_meas, dq_meas))
            else:
                tt = np.concatenate([ts, ts[-1:] + dt])
                r, _ = spline.evaluate(tt)
                out[1:] = r[:-1]
                self.desired = (r[-2, 0].copy(), r[-2, 1].copy(), r[-2, 2].copy())
                self._last_cmd = (r[-1, 0].copy(), r[-1, 1].copy(), r[-1, 2].copy())
                self._last_cmd_time = float(ts[-1])
        return out[:, 0], out[:, 1], out[:, 2]


class OnClock:
    """An executor read on another clock: ``update(t)`` asks ``executor`` at ``t + offset`` — the
    simulator's time 0 is the robot clock's ``offset`` (the clock at the simulator's last reset,
    ``CLOCK_START`` at the first), as :meth:`Simulator.follow` expects."""

    def __init__(self, executor: TrajectoryExecutor, offset: float):
        self.executor = executor
        self.offset = float(offset)

    def update(self, t: float, q_meas: np.ndarray, dq_meas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.executor.update(t + self.offset, q_meas, dq_meas)
