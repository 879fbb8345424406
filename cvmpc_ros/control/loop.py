"""The controller node's loop logic, ROS-free: staleness, goal handling, halting and braking.

:class:`ControlLoop` turns (joint state, goal, enable) events into joint commands with the
named controller; the ``controller`` node (:mod:`cvmpc_ros.nodes.controller_node`) only wires
topics, timers and parameters to it. Statuses are those of the node's ``/diagnostics``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: the command stream's state after a command: (q target (nq,) [rad], dq target (nq,) [rad/s] — None
#: before the first —, the safety filter's previous ddq (nq,) [rad/s^2] and its last command)
TargetState = tuple[Any, Any, np.ndarray, Any]

#: Status codes of the diagnostics.
IDLE = "idle"
MOVING = "moving"
REACHED = "reached"
HALTED_STALE = "halted-stale-state"
HALTED_LIMIT = "halted-limit"
REJECTED_GOAL = "rejected-goal"
STATUSES = (IDLE, MOVING, REACHED, HALTED_STALE, HALTED_LIMIT, REJECTED_GOAL)

#: [s] a joint state stamped further ahead of the node clock than this is stale (a clock mismatch,
#: e.g. wall-clock stamps against use_sim_time); less is scheduling jitter between /clock and the state
FUTURE_TOLERANCE = 1.0


@dataclass(frozen=True)
class LoopConfig:
    stale_timeout: float = 0.05  #: [s] stamp age (against the node clock) beyond which a state is stale
    receive_timeout: float = 0.25  #: [s] steady time without a state (or, sync, without an answer)
    sync: bool = False  #: lockstep: a step per new joint state
    world_frame: str = "world"
    goal_tolerance: float = 0.02  #: [m] reached: commanded tray within this of the goal
    rest_tolerance: float = 0.02  #: [-] reached: ||[v; w]|| of the commanded tray below this
    brake_acceleration_scale: float = 0.25  #: [-] of the joint acceleration limits when braking


@dataclass
class Tick:
    """One published command and the commanded tray state (world frame)."""

    q: np.ndarray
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


@dataclass
class _State:
    q: np.ndarray
    dq: np.ndarray
    stamp: float  #: [s] message stamp (node-clock time base)
    t_recv: float  #: [s] steady time of arrival


@dataclass
class _Stats:
    step_ms: deque[float] = field(default_factory=lambda: deque(maxlen=100))
    publish_t: deque[float] = field(default_factory=lambda: deque(maxlen=200))
    commands: int = 0
    goals_rejected: int = 0
    stale_halts: int = 0
    bad_states: int = 0
    state_age_ms: deque[float] = field(default_factory=lambda: deque(maxlen=100))
    tracking_dev: deque[float] = field(default_factory=lambda: deque(maxlen=100))  #: [rad] max |q - q_target|
    reanchors: int = 0
    fallbacks: int = 0  #: real time: periods sent from the previous step's plan (the step overran)


class ControlLoop:
    """The controller node's logic without ROS: goals, enable, staleness, braking, status.

    Args:
        controller: a :class:`~cvmpc_ros.control.controller.WaiterController`.
        cfg: timeouts, mode and tolerances.
    """

    def __init__(self, controller: Any, cfg: LoopConfig):
        self.ctl = controller
        self.cfg = cfg
        self.enabled = True
        self.latest: _State | None = None
        self.bad_state: tuple[str, float] | None = None  #: (reason, steady time) of a newer invalid state
        self.goal: np.ndarray | None = None  #: the active goal
        self.new_goal: np.ndarray | None = None  #: accepted, not yet active
        self.motion = IDLE  #: idle / moving / reached / halted-*
        self.reason = "waiting for /joint_states"
        self.last_rejection = ""
        self.rejected_flag = False  #: show rejected-goal until the next status change
        self.awaiting_since: float | None = None  #: sync: steady time of the unanswered command
        self.last_answered: float | None = None  #: sync: stamp of the last answered state
        self.dist: float = math.nan
        self._anchor_checked: float | None = None  #: t_recv of the last state compared with the target
        self._last_tick: Tick | None = None  #: the last computed tray state (reused while holding still)
        self.sent: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=5)  #: the last sent (q, dq) targets
        self.stats = _Stats()

    # ------------------------------------------------------------ status
    @property
    def status(self) -> str:
        return REJECTED_GOAL if self.rejected_flag else self.motion

    def _set_motion(self, motion: str, reason: str) -> None:
        if motion != self.motion:
            self.rejected_flag = False
        self.motion, self.reason = motion, reason

    # ------------------------------------------------------------ computing one period ahead
    def target_state(self) -> TargetState:
        """The command stream's state after the last computed command (the controller's target and
        the safety filter's memory): what the next command continues."""
        ctl = self.ctl
        return (None if ctl.q_target is None else ctl.q_target.copy(),
                None if ctl.dq_target is None else ctl.dq_target.copy(), ctl.safety.ddq_prev.copy(), ctl.safety.last)

    def rebase(self, state: TargetState) -> None:
        """Continue from ``state`` (a :meth:`target_state`, or the state after a planned command):
        real time computes each command from the one that goes out before it."""
        self.ctl.q_target, self.ctl.dq_target, ddq_prev, self.ctl.safety.last = state
        self.ctl.safety.ddq_prev = ddq_prev.copy()

    def will_step(self, now: float, t_steady: float) -> bool:
        """Whether :meth:`tick` now would run an MPC step (fresh states, a goal, enabled, not halted),
        rather than brake or hold (cheap: no step budget to plan for)."""
        if self.latest is None or not self.enabled or self.stale_reason(now, t_steady, record=False):
            return False
        return self.new_goal is not None or (self.goal is not None and not self.halted)  # a new goal resumes

    def prepare_fallback(self, tick: Tick | None, periods: int = 3
                         ) -> list[tuple[Tick, TargetState]]:
        """The commands for the ``periods`` periods after ``tick`` (just computed by an MPC step),
        from the step's own plan: the optimizer's next actions, chained through a copy of the
        safety filter. Real time sends them while later steps overrun their periods, so that the
        command stream has no gap.

        Returns [(fallback tick, the target and filter state after it)], empty when ``tick`` was not
        an MPC step (braking, holding); the chain stops where a command would need a position clamp.
        """
        ctl = self.ctl
        if tick is None or not tick.stepped or ctl.q_target is None or ctl.dq_target is None:
            return []
        saved = (ctl.safety.ddq_prev.copy(), ctl.safety.last)
        plan = ctl.mppi.mean[:periods].detach().to("cpu").double().numpy()
        q, dq = ctl.q_target, ctl.dq_target
        out: list[tuple[Tick, TargetState]] = []
        try:
            for ddq in plan:
                cmd = ctl.safety(q, dq, ddq)
                if cmd.rejected or "position" in cmd.reason or \
                        not all(np.all(np.isfinite(x)) for x in (cmd.q, cmd.dq, cmd.ddq)):
                    break
                out.append((self._tick(cmd.q, cmd.dq, cmd.ddq, stepped=False),
                            (cmd.q, cmd.dq, ctl.safety.ddq_prev.copy(), ctl.safety.last)))
                q, dq = cmd.q, cmd.dq
        finally:
            ctl.safety.ddq_prev, ctl.safety.last = saved
            self._last_tick = None  # _tick caches for holding still; these are not the current target
        return out

    @property
    def halted(self) -> bool:
        return self.motion in (HALTED_STALE, HALTED_LIMIT)

    # ------------------------------------------------------------ inputs
    def on_joint_state(self, q: np.ndarray, dq: np.ndarray, stamp: float, t_recv: float) -> None:
        """A valid joint state (configured order)."""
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
        return "enabled: waiting for a goal"

    # ------------------------------------------------------------ staleness
    def stale_reason(self, now: float, t_steady: float, record: bool = True) -> str:
        """'' when the newest joint state is usable at node-clock time ``now``, else why not
        (``record``: add its age to the statistics)."""
        c = self.cfg
        if self.bad_state is not None:
            return f"invalid joint state: {self.bad_state[0]}"
        s = self.latest
        if s is None:
            return "no joint state received"
        age = now - s.stamp
        if record:
            self.stats.state_age_ms.append(age * 1e3)
        if c.sync:
            # lockstep: the simulation clock advances only with the commands and restarts with the
            # bridge, so stamps say nothing about freshness: only an unanswered command can time out
            # (a republished state has the stamp already answered and is not answered again)
            if self.awaiting_since is not None and t_steady - self.awaiting_since > c.receive_timeout:
                return (f"no joint state for {(t_steady - self.awaiting_since) * 1e3:.0f} ms after a command "
                        f"(receive_timeout {c.receive_timeout * 1e3:.0f} ms)")
            return ""
        if age > c.stale_timeout:
            return (f"joint state is {age * 1e3:.0f} ms old by its stamp "
                    f"(stale_timeout {c.stale_timeout * 1e3:.0f} ms)")
        if age < -FUTURE_TOLERANCE:
            return (f"joint state stamped {-age:.3f} s ahead of the node clock (clock mismatch: "
                    f"use_sim_time?)")
        if t_steady - s.t_recv > c.receive_timeout:
            return (f"no joint state for {(t_steady - s.t_recv) * 1e3:.0f} ms "
                    f"(receive_timeout {c.receive_timeout * 1e3:.0f} ms)")
        return ""

    def check(self, now: float, t_steady: float) -> str:
        """Update the status for staleness (enter halted-stale-state); returns the stale reason."""
        why = self.stale_reason(now, t_steady)
        if why and self.latest is not None:
            if self.motion != HALTED_STALE:
                self.stats.stale_halts += 1
            self._set_motion(HALTED_STALE, why)
            self.goal = None
        elif not why and self.motion == HALTED_STALE:
            if self.new_goal is None:
                self.reason = "joint states fresh again: waiting for a new goal"
        return why

    def active(self) -> bool:
        """Sync mode: whether a state must be answered (a goal to drive to, or a target still moving)."""
        dq_t = self.ctl.dq_target
        moving = dq_t is not None and bool(np.any(dq_t != 0.0))
        return moving or (self.enabled and (self.goal is not None or self.new_goal is not None))

    # ------------------------------------------------------------ one control period
    def tick(self, now: float, t_steady: float) -> Tick | None:
        """One control period at node-clock time ``now``: the command to publish, or None (no state yet)."""
        from cvmpc_ros.errors import CvmpcError

        stale = self.check(now, t_steady)
        s = self.latest
        if s is None:
            return None
        ctl = self.ctl
        if ctl.q_target is None or ctl.dq_target is None:
            if stale:
                return None
            ctl.reset(s.q, s.dq)
        if stale:
            # sync: the simulation moves only on commands, so a stale state is not answered (and a
            # restarted bridge is never sent the old target); real time: brake from the last
            # target, unless the newest state says the robot is elsewhere (a restarted simulator)
            return None if self.cfg.sync else self._brake(anchor=s)
        if self.new_goal is not None and self.enabled:
            self.goal, self.new_goal = self.new_goal, None
            ctl.set_goal(self.goal)
            ctl.mppi.reset()
            self._set_motion(MOVING, "driving to the goal")
        if self.goal is None or not self.enabled or self.halted:
            if self.motion == IDLE:
                self.reason = "waiting for a goal" if self.enabled else "disabled through ~/enable"
            return self._brake(anchor=s)
        dev = self.tracking_error(s)
        self.stats.tracking_dev.append(dev)
        tracking = dev <= ctl.spec.rollout.reanchor_tolerance
        self.stats.reanchors += not tracking
        try:
            # tracking: the step runs from its own target (the measured state lags it by the loop's
            # latency); otherwise it re-anchors to the measured state
            res = ctl.step(ctl.q_target, ctl.dq_target) if tracking else ctl.step(s.q, s.dq)
        except (CvmpcError, RuntimeError, ValueError) as exc:
            self.goal = None
            self._set_motion(HALTED_LIMIT, f"controller step failed: {exc}")
            return self._brake(anchor=s)
        cmd = res.command
        self.stats.step_ms.append(res.step_ms)
        finite = all(np.all(np.isfinite(x)) for x in (cmd.q, cmd.dq, cmd.ddq))
        if cmd.rejected or not finite or "position" in cmd.reason:
            self.goal = None
            why = cmd.reason if finite else "non-finite command"
            self._set_motion(HALTED_LIMIT, f"safety filter: {why}")
            if not finite:
                ctl.q_target, ctl.dq_target = s.q.copy(), np.zeros_like(s.q)
            return self._brake(anchor=s)
        tk = self._tick(cmd.q, cmd.dq, cmd.ddq, stepped=True, step_ms=res.step_ms)
        assert self.goal is not None
        self.dist = float(np.linalg.norm(tk.p - self.goal))
        if self.dist < self.cfg.goal_tolerance and math.hypot(float(np.linalg.norm(tk.v)),
                                                              float(np.linalg.norm(tk.w))) < self.cfg.rest_tolerance:
            self._set_motion(REACHED, f"tray within {self.dist * 1e3:.1f} mm of the goal, at rest")
        elif self.motion == REACHED:
            self._set_motion(MOVING, "driving to the goal")
        return tk

    def brake_acceleration(self, dq: np.ndarray) -> np.ndarray:
        """(nq,) [rad/s^2] synchronised braking: every joint decelerates along the current joint-space
        direction so that the one needing longest stops at ``brake_acceleration_scale`` of its
        acceleration limit (at full scale and for one period this is ``SafetyFilter.brake``).

        A full-limit stop would decelerate the tray far beyond mu g: the object would slip.
        """
        safety = self.ctl.safety
        a = self.cfg.brake_acceleration_scale * safety.a_max
        t_stop = float(np.max(np.abs(dq) / a))
        dt = safety.cfg.dt
        return -dq / max(t_stop, dt)

    def _brake(self, anchor: _State) -> Tick:
        """Brake the target to rest (:meth:`brake_acceleration`, integrated by the safety filter, which
        also keeps the jerk, velocity and position limits); re-anchor to the measured state
        ``anchor`` first if the target has drifted from it (e.g. a restarted robot)."""
        ctl = self.ctl
        q_t, dq_t = ctl.q_target, ctl.dq_target
        assert q_t is not None and dq_t is not None
        # compare each state once: a state that stopped coming says nothing about the braking target
        if anchor.t_recv != self._anchor_checked and \
                self.tracking_error(anchor) > ctl.spec.rollout.reanchor_tolerance:
            q_t, dq_t = anchor.q.copy(), anchor.dq.copy()
        self._anchor_checked = anchor.t_recv
        if not np.any(dq_t != 0.0):
            cmd_q, cmd_dq, cmd_ddq = q_t.copy(), np.zeros_like(q_t), np.zeros_like(q_t)
            ctl.safety.reset()
        else:
            cmd = ctl.safety(q_t, dq_t, self.brake_acceleration(dq_t))
            cmd_q, cmd_dq, cmd_ddq = cmd.q, cmd.dq, cmd.ddq
            # floating point can leave a tiny residual: snap it to rest
            if np.max(np.abs(cmd_dq)) < 1e-9:
                cmd_dq = np.zeros_like(cmd_dq)
        ctl.q_target, ctl.dq_target = cmd_q, cmd_dq
        return self._tick(cmd_q, cmd_dq, cmd_ddq, stepped=False)

    def _tick(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, stepped: bool, step_ms: float = 0.0) -> Tick:
        last = self._last_tick
        if last is not None and np.array_equal(q, last.q) and np.array_equal(dq, last.dq) \
                and np.array_equal(ddq, last.ddq):  # holding still: the same tray state
            return Tick(q=q, dq=dq, ddq=ddq, p=last.p, R=last.R, v=last.v, w=last.w, a=last.a, alpha=last.alpha,
                        stepped=stepped, step_ms=step_ms)
        # one state: Pinocchio (~30 us) rather than the batched torch recursion (~1 ms of small ops);
        # the two agree to 1e-14 (test_kinematics)
        st = self.ctl.panda.tray_state(np.ascontiguousarray(q, dtype=np.float64),
                                       np.ascontiguousarray(dq, dtype=np.float64),
                                       np.ascontiguousarray(ddq, dtype=np.float64))
        self._last_tick = Tick(q=q, dq=dq, ddq=ddq, p=st["p"], R=st["R"], v=st["v"], w=st["w"], a=st["a"],
                               alpha=st["alpha"], stepped=stepped, step_ms=step_ms)
        return self._last_tick

    def tracking_error(self, s: _State) -> float:
        """[rad] max |q_meas - q_target| against the closest of the last few *sent* targets (and the
        current one): a measured state reflects a command sent one or two periods ago, so comparing
        it with the newest target would mistake the loop's latency for a tracking error."""
        cands = [q for q, _ in self.sent]
        if self.ctl.q_target is not None:
            cands.append(self.ctl.q_target)
        if not cands:
            return 0.0
        return float(min(np.max(np.abs(s.q - q)) for q in cands))

    def published(self, t_steady: float, tick: Tick | None = None) -> None:
        """Record a published command (loop-rate statistics, sent targets; sync: now awaiting the next state)."""
        if tick is not None:
            self.sent.append((tick.q, tick.dq))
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
            "invalid_joint_states": self.stats.bad_states,
            "tracking_error_rad_max": max(self.stats.tracking_dev, default=0.0),
            "reanchors": self.stats.reanchors,
            "fallbacks": self.stats.fallbacks,
        }
        why = self.last_rejection if status == REJECTED_GOAL else self.reason
        message = f"{status}: {why}" if why else status
        return level, message, values
