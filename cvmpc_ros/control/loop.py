"""The controller node's loop logic, ROS-free: staleness, goal handling, halting, the messages.

:class:`ControlLoop` turns (joint state, goal, enable) events into one rolling joint trajectory
per control period (:mod:`cvmpc_ros.control.rolling`) with the named controller; the
``controller`` node (:mod:`cvmpc_ros.nodes.controller_node`) only wires topics, timers and
parameters to it, and the in-process evaluation drives it the same way. Everything is timed by
the robot's clock, i.e. the joint states' stamps (``t`` below), never by the node's own clock:
the commands' stamps are the robot's, so the controller and the robot cannot disagree about time
whatever ``use_sim_time`` says. Statuses are those of the node's ``/diagnostics``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cvmpc_ros.control.joint_trajectory import JointTrajectory
from cvmpc_ros.control.motion_bounds import MotionBounds
from cvmpc_ros.control.rolling import RollingPlanner
from cvmpc_ros.evaluation.metrics import GOAL_TOLERANCE, REST_TOLERANCE, at_goal_at_rest

#: Status codes of the diagnostics.
IDLE = "idle"
MOVING = "moving"
REACHED = "reached"
HALTED_STALE = "halted-stale-state"
HALTED_LIMIT = "halted-limit"
REJECTED_GOAL = "rejected-goal"
STATUSES = (IDLE, MOVING, REACHED, HALTED_STALE, HALTED_LIMIT, REJECTED_GOAL)
#: the reason's tail while a halt has disabled the controller (``halt_disables``)
DISABLED_BY_HALT = "disabled (halt_disables): call ~/enable with true, then send a new goal"


@dataclass(frozen=True)
class LoopConfig:
    stale_timeout: float = 0.05  #: [s] real time: steady time without a joint state of a new stamp: stale
    receive_timeout: float = 1.0  #: [s] sync: steady time without an answer to a command: stale
    sync: bool = False  #: lockstep: a step per new joint state
    world_frame: str = "world"
    #: [m] reached: commanded tray within this of the goal (:func:`~cvmpc_ros.evaluation.metrics.at_goal_at_rest`)
    goal_tolerance: float = GOAL_TOLERANCE
    rest_tolerance: float = REST_TOLERANCE  #: [-] reached: ||[v; w]|| of the commanded tray below this
    #: enabled from the start (the simulation); False: disabled until ``set_enabled(True)`` (the real arm)
    start_enabled: bool = True
    #: a halt (stale or invalid state, a limit) also disables: motion resumes only after
    #: ``set_enabled(True)`` and then a new goal (the real arm); False: a new goal alone resumes
    halt_disables: bool = False


@dataclass
class Tick:
    """One period's message and the commanded tray state at its newest knot (world frame)."""

    trajectory: JointTrajectory  #: the rolling trajectory to send
    k: int  #: its period
    t_knot: float  #: [s] robot time of the knot below
    q: np.ndarray  #: (nq,) [rad] the knot: the MPC's new one, or (braking) the last committed
    dq: np.ndarray
    ddq: np.ndarray
    p: np.ndarray  #: (3,) [m]
    R: np.ndarray  #: (3, 3)
    v: np.ndarray  #: (3,) [m/s]
    w: np.ndarray  #: (3,) [rad/s]
    a: np.ndarray  #: (3,) [m/s^2]
    alpha: np.ndarray  #: (3,) [rad/s^2]
    stepped: bool  #: the MPC ran (False: braking / holding)
    step_ms: float = 0.0
    reanchored: bool = False  #: the knots restarted from the measured state


@dataclass
class _State:
    q: np.ndarray
    dq: np.ndarray
    stamp: float  #: [s] message stamp (the robot's clock)
    t_recv: float  #: [s] steady time of arrival


@dataclass
class _Stats:
    step_ms: deque[float] = field(default_factory=lambda: deque(maxlen=100))
    #: real time: steps whose budget cut the optimizer's iterations short (``step_budget``)
    short_steps: int = 0
    steps: int = 0  #: MPC steps run
    publish_t: deque[float] = field(default_factory=lambda: deque(maxlen=200))
    commands: int = 0
    goals_rejected: int = 0
    stale_halts: int = 0
    bad_states: int = 0
    state_age_ms: deque[float] = field(default_factory=lambda: deque(maxlen=100))
    tracking_dev: deque[float] = field(default_factory=lambda: deque(maxlen=100))  #: [rad] max |q_meas - q_desired|
    reanchors: int = 0
    skipped: int = 0  #: real time: ticks that found their period already sent (the robot clock lagged)
    late_ticks: int = 0  #: real time: ticks a period late, that sent the message they had missed
    clock_jumps: int = 0  #: joint-state stamps that jumped (a restarted robot): a new grid
    limit_halts: int = 0  #: entries into halted-limit
    bounds_halts: int = 0  #: of them, steps whose message would have left the motion bounds
    #: steps sent without the optimizer's planned knots, which alone would have left the motion bounds
    bounds_trims: int = 0


class ControlLoop:
    """The controller node's logic without ROS: goals, enable, staleness, braking, status, messages.

    Args:
        controller: a :class:`~cvmpc_ros.control.controller.WaiterController`.
        planner: the rolling-trajectory planner over that controller.
        cfg: timeouts, mode, tolerances, the start and halt policies.
        bounds: where every sent knot must stay (None: no check); a step whose message would leave
            them is not sent: the loop halts with ``halted-limit`` and brakes after the committed knots.
    """

    def __init__(self, controller: Any, planner: RollingPlanner, cfg: LoopConfig, bounds: MotionBounds | None = None):
        self.ctl = controller
        self.planner = planner
        self.cfg = cfg
        self.bounds = bounds
        self.enabled = cfg.start_enabled
        self.latest: _State | None = None
        self.bad_state: tuple[str, float] | None = None  #: (reason, steady time) of a newer invalid state
        self.goal: np.ndarray | None = None  #: the active goal
        self.new_goal: np.ndarray | None = None  #: accepted, not yet active
        self.motion = IDLE  #: idle / moving / reached / halted-*
        self.reason = "waiting for /joint_states" if cfg.start_enabled else \
            "disabled at start (start_enabled false): call ~/enable with true, then send a goal"
        self.last_rejection = ""
        self.rejected_flag = False  #: show rejected-goal until the next status change
        self.halt_cause = ""  #: why the last halt began
        #: the motion bounds' reference (:meth:`MotionBounds.reference`): the start state, then the knot
        #: where each goal's motion begins (a motion may move back in, never creep further out)
        self.bounds_ref: tuple[float, np.ndarray] | None = None
        self.awaiting_since: float | None = None  #: sync: steady time of the unanswered command
        self.last_answered: float | None = None  #: sync: stamp of the last answered state
        self.dist: float = math.nan
        self.started = False  #: the planner's grid is set (first tick with a state)
        self.goal_seed: int | None = None  #: the optimizer's noise seed at each new goal (None: its config's)
        self._last_tick: Tick | None = None
        self.stats = _Stats()
        self.iterations = float(controller.mppi.config.iterations)  #: the optimizer's iterations per step

    # ------------------------------------------------------------ status
    @property
    def status(self) -> str:
        return REJECTED_GOAL if self.rejected_flag else self.motion

    def _set_motion(self, motion: str, reason: str) -> None:
        if motion != self.motion:
            self.rejected_flag = False
        self.motion, self.reason = motion, reason

    def _halt(self, motion: str, why: str) -> None:
        """Enter a halt: no goal (active or pending); with ``halt_disables`` also disabled."""
        if motion == HALTED_LIMIT and self.motion != HALTED_LIMIT:
            self.stats.limit_halts += 1
        self.goal = self.new_goal = None
        if self.cfg.halt_disables:
            self.enabled = False
        self.halt_cause = why
        self._set_motion(motion, self._halt_text(why))

    def _halt_text(self, why: str) -> str:
        if self.cfg.halt_disables and not self.enabled:
            return f"{why}; {DISABLED_BY_HALT}"
        return why

    @property
    def halted(self) -> bool:
        return self.motion in (HALTED_STALE, HALTED_LIMIT)

    def status_log(self) -> tuple[str, str]:
        """(severity, text) of the node's log line for the status now: 'warning' for a halt, 'info'
        for idle, moving and reached, '' for rejected-goal (its rejection is logged, throttled,
        where it happens); the text names the reason (rejected-goal: the last rejection)."""
        st = self.status
        text = f"status {st}: {self.reason if st != REJECTED_GOAL else self.last_rejection}"
        if st in (HALTED_STALE, HALTED_LIMIT):
            return "warning", text
        return ("" if st == REJECTED_GOAL else "info"), text

    # ------------------------------------------------------------ inputs
    def on_joint_state(self, q: np.ndarray, dq: np.ndarray, stamp: float, t_recv: float) -> None:
        """A valid joint state (configured order). A repeated stamp is no news (not fresher); a stamp
        that jumps back (a restarted robot or simulator) or over a second ahead starts a new grid
        at the measured state."""
        if self.latest is not None and self.bad_state is None:
            if stamp == self.latest.stamp and np.array_equal(q, self.latest.q):
                return
            if stamp < self.latest.stamp or stamp > self.latest.stamp + 1.0:
                self.started = False
                self.stats.clock_jumps += 1
        self.latest = _State(np.asarray(q, dtype=np.float64), np.asarray(dq, dtype=np.float64), float(stamp),
                             float(t_recv))
        self.bad_state = None
        self.awaiting_since = None

    def on_bad_joint_state(self, reason: str, t_recv: float) -> None:
        """A joint state with a missing joint or non-finite values: stale until a valid one."""
        self.bad_state = (reason, float(t_recv))
        self.stats.bad_states += 1

    def on_goal(self, position: np.ndarray, frame_id: str) -> str:
        """Validate a goal; '' if accepted (active from the next step), else the rejection reason."""
        from cvmpc_ros.errors import CvmpcError

        why = ""
        if not self.enabled:
            why = "controller disabled (call ~/enable with true first)"
        elif frame_id != self.cfg.world_frame:
            why = f"goal frame '{frame_id}' is not '{self.cfg.world_frame}'" if frame_id else \
                f"goal has an empty frame_id (must be '{self.cfg.world_frame}')"
        else:
            try:
                g = self.ctl.workspace.check(position)
            except CvmpcError as exc:
                why = str(exc)
        if why:
            self.last_rejection = why
            self.rejected_flag = True
            self.stats.goals_rejected += 1
            return why
        self.new_goal = g
        self.rejected_flag = False
        return ""

    def reject(self, why: str) -> None:
        """A goal message that could not even be converted (e.g. non-finite)."""
        self.last_rejection = why
        self.rejected_flag = True
        self.stats.goals_rejected += 1

    def set_enabled(self, on: bool) -> str:
        self.enabled = bool(on)
        if not on:
            self.goal = self.new_goal = None
            if not self.halted:
                self._set_motion(IDLE, "disabled through ~/enable")
            return "disabled: braking to rest, goals are rejected"
        if self.motion == IDLE:
            self.reason = "enabled: waiting for a goal"
        elif self.halted:
            self.reason = f"enabled again after the halt ({self.halt_cause}): waiting for a new goal"
        return "enabled: waiting for a goal"

    # ------------------------------------------------------------ staleness
    def robot_time(self, t_steady: float) -> float:
        """[s] the robot's clock now: the newest state's stamp plus the steady time since it came
        (sync: the stamp itself — the simulation waits for the answer)."""
        assert self.latest is not None
        if self.cfg.sync:
            return self.latest.stamp
        return self.latest.stamp + max(0.0, t_steady - self.latest.t_recv)

    def tick_time(self, t_steady: float) -> float:
        """[s] the robot time a tick at steady time ``t_steady`` computes its message for: now
        (sync), one control period ahead (real time: the node sends the message at its next tick,
        during the period it is for); 0 before the first joint state."""
        if self.latest is None:
            return 0.0
        return self.robot_time(t_steady) + (0.0 if self.cfg.sync else self.ctl.dt)

    def stale_reason(self, t_steady: float) -> str:
        """'' when the newest joint state is usable at steady time ``t_steady``, else why not."""
        c = self.cfg
        if self.bad_state is not None:
            return f"invalid joint state: {self.bad_state[0]}"
        s = self.latest
        if s is None:
            return "no joint state received"
        if c.sync:
            # lockstep: the simulation clock advances only with the commands, so only an unanswered
            # command can time out (a republished state has the stamp already answered)
            if self.awaiting_since is not None and t_steady - self.awaiting_since > c.receive_timeout:
                return (f"no joint state for {(t_steady - self.awaiting_since) * 1e3:.0f} ms after a command "
                        f"(receive_timeout {c.receive_timeout * 1e3:.0f} ms)")
            return ""
        age = t_steady - s.t_recv
        self.stats.state_age_ms.append(age * 1e3)
        if age > c.stale_timeout:
            return (f"no new joint state for {age * 1e3:.0f} ms (stale_timeout {c.stale_timeout * 1e3:.0f} ms)")
        return ""

    def check(self, t_steady: float) -> str:
        """Update the status for staleness (enter halted-stale-state); returns the stale reason."""
        why = self.stale_reason(t_steady)
        if why and self.latest is not None:
            if self.motion != HALTED_STALE:
                self.stats.stale_halts += 1
                # a goal accepted before the halt, never active, must not resume motion: dropped
                self._halt(HALTED_STALE, why)
            else:
                self.goal = None
                self._set_motion(HALTED_STALE, self._halt_text(why))
        elif not why and self.motion == HALTED_STALE:
            if self.new_goal is None:
                self.reason = ("joint states fresh again: waiting for a new goal" if self.enabled else
                               f"joint states fresh again; {DISABLED_BY_HALT}")
        return why

    def active(self) -> bool:
        """Sync mode: whether a state must be answered (a goal to drive to, or a trajectory still moving)."""
        moving = self.started and not self.planner.at_rest
        return moving or (self.enabled and (self.goal is not None or self.new_goal is not None))

    @property
    def state_waiting(self) -> bool:
        """Sync mode: a joint state waits for its answer (one came, and no command went out since:
        the simulation waits for the controller)."""
        return self.cfg.sync and self.latest is not None and self.awaiting_since is None

    # ------------------------------------------------------------ one control period
    def tick(self, t: float, t_steady: float) -> Tick | None:
        """The message of the period robot time ``t`` [s] lies in, or None (no state yet, stale in
        sync mode, or this period's message was sent already)."""
        from cvmpc_ros.errors import CvmpcError

        stale = self.check(t_steady)
        s = self.latest
        if s is None:
            return None
        if stale and self.cfg.sync:
            return None  # lockstep moves only on commands: a stale state is not answered
        pl = self.planner
        if not self.started:
            # grid index 1 at the middle of this tick's period: real-time ticks land mid-period
            pl.reset(s.q, t - 1.5 * pl.period)
            self.started = True
            if self.bounds is not None:
                self.bounds_ref = self.bounds.reference(s.q)
        k = pl.index(t)
        if k <= pl.last_k:  # a tick early in the period it already served: the next one sends
            self.stats.skipped += 1
            return None
        if pl.last_k >= 0 and k <= pl.last_k + 1 + pl.cfg.commit_periods - 3:
            # a late tick (or on time) sends the next period's message, whose content does not
            # depend on when it is sent: arriving within the commit budget it changes nothing
            self.stats.late_ticks += k > pl.last_k + 1
            k = pl.last_k + 1
        ctl = self.ctl
        if self.new_goal is not None and self.enabled and not stale:
            self.goal, self.new_goal = self.new_goal, None
            ctl.set_goal(self.goal)
            ctl.mppi.reset(seed=self.goal_seed)
            self._set_motion(MOVING, "driving to the goal")
            if self.bounds is not None:
                self.bounds_ref = self.bounds.reference(pl.knot(k)[0])
        step = bool(not stale and self.goal is not None and self.enabled and not self.halted)
        if not step and self.motion == IDLE:
            self.reason = "waiting for a goal" if self.enabled else \
                "disabled: call ~/enable with true, then send a goal"
        reanchored = False
        if not stale:
            dev = self.tracking_error(s)
            self.stats.tracking_dev.append(dev)
            if dev > ctl.spec.rollout.reanchor_tolerance:
                self.stats.reanchors += 1
                pl.reanchor(s.q, s.dq, s.stamp, k)
                reanchored = True
                if self.bounds is not None and self.bounds_ref is not None:  # found further out: from there
                    box, depth = self.bounds.reference(s.q)
                    self.bounds_ref = (max(box, self.bounds_ref[0]), np.maximum(depth, self.bounds_ref[1]))
        if step and pl.last_k >= 0 and k > pl.last_k + 1:
            ctl.mppi.shift(k - pl.last_k - 1)  # periods the warm start skipped
        try:
            plan = pl.plan(k, step=step)
        except (CvmpcError, RuntimeError, ValueError) as exc:
            self._halt(HALTED_LIMIT, f"controller step failed: {exc}")
            plan = pl.plan(k, step=False)
            step = False
        step_ms = 0.0
        if step and plan.step is not None:
            cmd = plan.step.command
            step_ms = float(plan.step.step_ms)
            self.stats.step_ms.append(step_ms)
            self.stats.steps += 1
            self.stats.short_steps += plan.step.info.get("iterations", self.iterations) < self.iterations
            if cmd.rejected or "position" in cmd.reason:
                self._halt(HALTED_LIMIT, f"safety filter: {cmd.reason}")
                plan = pl.plan(k, step=False)  # replaces this period's message: brake after the committed knots
                step = False
        if self.bounds is not None:
            plan, step = self._check_bounds(plan, k, step)
        traj = plan.trajectory
        for x in (traj.positions, traj.velocities, traj.accelerations):
            if not np.all(np.isfinite(x)):  # never: the safety filter and the tail are finite
                raise RuntimeError("non-finite trajectory")
        if step and plan.new is not None:
            q, dq, ddq = plan.new
            t_knot = pl.time(plan.new_index)
        else:
            j = k + pl.cfg.commit_periods - 1
            q, dq, ddq = pl.knot(j)
            t_knot = pl.time(j)
        tk = self._tick(traj, k, t_knot, q, dq, ddq, stepped=step, step_ms=step_ms, reanchored=reanchored)
        if step:
            assert self.goal is not None
            self.dist = float(np.linalg.norm(tk.p - self.goal))
            speed = math.hypot(float(np.linalg.norm(tk.v)), float(np.linalg.norm(tk.w)))
            # the episode judge's test of one period, fed the *commanded* tray (the newest knot), not the
            # simulated or measured one, and without the at-rest streak: the status says what the plan
            # does now; whether the goal was reached is for the evaluation (GoalJudge) or the demonstrator
            if at_goal_at_rest(self.dist, speed, self.cfg.goal_tolerance, self.cfg.rest_tolerance):
                self._set_motion(REACHED, f"tray within {self.dist * 1e3:.1f} mm of the goal, at rest")
            elif self.motion == REACHED:
                self._set_motion(MOVING, "driving to the goal")
        return tk

    def _check_bounds(self, plan: Any, k: int, step: bool) -> tuple[Any, bool]:
        """The message of period k within the motion bounds: a step's message that would leave them
        only by the optimizer's planned knots is sent without them (braking from the MPC's new knot;
        ``bounds_trims``); one that would leave them otherwise is replaced by braking after the
        committed knots (halted-limit, the first offending knot in the reason). A braking message is
        sent whatever it does (stopping is all there is left); where it leaves the bounds the reason
        says so."""
        assert self.bounds is not None
        traj = plan.trajectory
        why = self.bounds.check(traj.positions, traj.times, self.bounds_ref)
        if not why:
            return plan, step
        if step and plan.new is not None and self.planner.cfg.plan_periods > 0:
            # only the optimizer's planned knots may be out (never committed: the next message starts
            # from the same knots): send the step without them, braking from its new knot
            short = self.planner.without_plan(plan)
            if not self.bounds.check(short.trajectory.positions, short.trajectory.times, self.bounds_ref):
                self.stats.bounds_trims += 1
                return short, step
        if step:
            self.stats.bounds_halts += 1
            self._halt(HALTED_LIMIT, f"motion bounds: {why}")
            plan = self.planner.plan(k, step=False)
            step = False
            also = self.bounds.check(plan.trajectory.positions, plan.trajectory.times, self.bounds_ref)
            if also:
                self.reason += f" (the stop too: {also})"
        elif not self.halted:
            self._halt(HALTED_LIMIT, f"motion bounds, braking: {why}")
        return plan, step

    def _tick(self, traj: JointTrajectory, k: int, t_knot: float, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray,
              stepped: bool, step_ms: float, reanchored: bool) -> Tick:
        last = self._last_tick
        if last is not None and np.array_equal(q, last.q) and np.array_equal(dq, last.dq) \
                and np.array_equal(ddq, last.ddq):  # holding still: the same tray state
            p, R, v, w, a, al = last.p, last.R, last.v, last.w, last.a, last.alpha
        else:
            # one state: Pinocchio (~30 us) rather than the batched torch recursion (~1 ms of small ops)
            st = self.ctl.panda.tray_state(np.ascontiguousarray(q, dtype=np.float64),
                                           np.ascontiguousarray(dq, dtype=np.float64),
                                           np.ascontiguousarray(ddq, dtype=np.float64))
            p, R, v, w, a, al = st["p"], st["R"], st["v"], st["w"], st["a"], st["alpha"]
        self._last_tick = Tick(trajectory=traj, k=k, t_knot=t_knot, q=q, dq=dq, ddq=ddq, p=p, R=R, v=v, w=w,
                               a=a, alpha=al, stepped=stepped, step_ms=step_ms, reanchored=reanchored)
        return self._last_tick

    def tracking_error(self, s: _State) -> float:
        """[rad] max |q_meas - q_desired| at the measured state's time, along what was sent."""
        if not self.started or self.planner.last is None:
            return 0.0
        q, _, _ = self.planner.desired(s.stamp)
        return float(np.max(np.abs(s.q - q)))

    def published(self, t_steady: float) -> None:
        """Record a published message (loop-rate statistics; sync: now awaiting the next state)."""
        self.stats.commands += 1
        self.stats.publish_t.append(t_steady)
        if self.cfg.sync:
            self.awaiting_since = t_steady
            if self.latest is not None:
                self.last_answered = self.latest.stamp

    # ------------------------------------------------------------ diagnostics
    def loop_rate(self, t_steady: float, window: float = 2.0) -> float:
        ts = [t for t in self.stats.publish_t if t >= t_steady - window]
        if len(ts) < 2:
            return 0.0
        return (len(ts) - 1) / (ts[-1] - ts[0]) if ts[-1] > ts[0] else 0.0

    def diagnostics(self, t_steady: float) -> tuple[str, str, dict[str, object]]:
        """(level, message, values) of the diagnostics status."""
        status = self.status
        level = {IDLE: "ok", MOVING: "ok", REACHED: "ok", REJECTED_GOAL: "warn"}.get(status, "error")
        steps = np.asarray(self.stats.step_ms, dtype=np.float64)
        ages = np.asarray(self.stats.state_age_ms, dtype=np.float64)
        periods = np.diff(np.asarray(self.stats.publish_t, dtype=np.float64)) * 1e3  # [ms] the last 200
        values: dict[str, object] = {
            "status": status,
            "reason": self.reason,
            "last_rejection": self.last_rejection,
            "loop_rate_hz": self.loop_rate(t_steady),
            "step_ms_median": float(np.median(steps)) if steps.size else 0.0,
            "step_ms_p95": float(np.percentile(steps, 95)) if steps.size else 0.0,
            "step_ms_max": float(steps.max()) if steps.size else 0.0,
            "short_steps": self.stats.short_steps,
            "steps": self.stats.steps,
            "publish_period_ms_p95": float(np.percentile(periods, 95)) if periods.size else 0.0,
            "publish_period_ms_max": float(periods.max()) if periods.size else 0.0,
            "state_age_ms_median": float(np.median(ages)) if ages.size else 0.0,
            "state_age_ms_max": float(ages.max()) if ages.size else 0.0,
            "enabled": self.enabled,
            "goal": [] if self.goal is None else self.goal.tolist(),
            "distance_to_goal_m": self.dist if self.goal is not None else math.nan,
            "commands_published": self.stats.commands,
            "goals_rejected": self.stats.goals_rejected,
            "stale_halts": self.stats.stale_halts,
            "limit_halts": self.stats.limit_halts,
            "bounds_halts": self.stats.bounds_halts,
            "bounds_trims": self.stats.bounds_trims,
            "invalid_joint_states": self.stats.bad_states,
            "tracking_error_rad_max": max(self.stats.tracking_dev, default=0.0),
            "reanchors": self.stats.reanchors,
            "skipped_ticks": self.stats.skipped,
            "late_ticks": self.stats.late_ticks,
        }
        why = self.last_rejection if status == REJECTED_GOAL else self.reason
        message = f"{status}: {why}" if why else status
        return level, message, values


def clock_offset_note(stamp: float, node_time: float) -> str:
    """The node's note when the joint states' clock and its own disagree by over a second, '' if
    not: the joint state's ``stamp`` and the node clock's ``node_time`` [s]. Nothing to set: the
    commands are stamped on the joint states' clock, whatever ``use_sim_time`` says."""
    off = node_time - stamp
    if abs(off) > 1.0:
        return (f"joint states are stamped {off:+.1f} s from this node's clock: commands are stamped "
                f"on the joint states' clock, nothing to set (use_sim_time:=true would align this "
                f"node's log times with the robot's)")
    return ""
