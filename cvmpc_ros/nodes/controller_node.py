"""``controller``: the ROS 2 node that runs a named waiter controller (MPC now, CV-MPC later).

It reads the measured joint state on ``/joint_states`` and the tray goal on ``/goal_pose`` and
publishes one-point joint targets (q, dq, ddq) on ``joint_command`` at ``rate`` Hz, plus the
commanded tray motion (``/tray/pose``, ``/tray/twist``, ``/tray/accel``; exact kinematics of the
commanded (q, dq, ddq), world frame) and ``/diagnostics`` (about 1 Hz and on every status change).

Two ways of being driven (parameter ``sync``):

* real time (default): a steady-clock timer ticks every 1/``rate`` s. Each tick publishes the
  command computed in the previous tick and then computes the next one from the newest joint state,
  so the commands leave on the timer's grid whatever the step's duration (one period of latency on
  the measured state; the MPC runs from its own target anyway). A command computed ahead is dropped
  (undone) if the states went stale or the loop was halted or disabled meanwhile;
* sync (lockstep with ``sim_bridge`` in sync mode): one control step per joint state with a new
  stamp, no timer, so that slow steps still give exact experiments. While there is nothing to do
  (no goal, disabled or halted, and the target at rest) states are not answered, and the
  simulation waits; a new goal answers the newest state at once.

Status codes (diagnostics ``message`` and value ``status``), in the spirit of MoveIt Servo:

* ``idle`` — no goal (or disabled through ``~/enable``): the target is braked to rest and held;
* ``moving`` — driving the tray to the goal;
* ``reached`` — the commanded tray is within 2 cm of the goal with ||[v; w]|| < 0.02 (the
  controller keeps controlling);
* ``halted-stale-state`` — the joint states are stale (older than ``stale_timeout`` by their
  stamps against the node clock, none received for ``receive_timeout`` of steady time — the
  simulation clock stops with a dead bridge —, a configured joint missing, or non-finite values;
  in sync mode, where the simulation clock only moves with the commands, no answer to a command
  within ``receive_timeout``):
  the target is braked to rest from the last commanded target, all joints together (the
  joint-space direction is kept) at ``brake_acceleration_scale`` of the acceleration limits, through
  the safety filter
  (sync mode: stale states are not answered — the simulation only moves on commands); motion
  resumes only on fresh states *and* a goal received after the halt;
* ``halted-limit`` — the safety filter had to clamp the command at a joint position limit, or the
  controller produced no usable command: braked to rest, resumes on a new goal;
* ``rejected-goal`` — the last goal was dropped (non-finite, frame not ``world_frame``, outside the
  workspace box, or the controller disabled); the last safe behaviour is kept. It shows until the
  next status change; the reason stays in the value ``last_rejection``.

The ROS-free part (:class:`ControlLoop`: the state machine, braking, staleness, reached) is
testable without a ROS graph; the node only converts messages and owns timers and QoS.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

HELP = """\
A named waiter controller as a ROS 2 node (node name 'controller').

Subscribes:
  /joint_states      sensor_msgs/JointState     measured q, dq of panda_joint1..7 (best-effort,
                                                sensor-data QoS, depth 1; reliable in sync mode)
  /goal_pose         geometry_msgs/PoseStamped  tray goal position, frame 'world' (world_frame);
                                                the orientation is not used (the tray is kept level)
Publishes:
  joint_command      trajectory_msgs/JointTrajectory  one point (q, dq, ddq) at 'rate' Hz,
                                                time_from_start 1/rate, stamped with the node clock
                                                (sync: the answered state's stamp)
  /tray/pose         geometry_msgs/PoseStamped   commanded tray pose, frame 'world'
  /tray/twist        geometry_msgs/TwistStamped  commanded tray velocity [v; w], frame 'world'
  /tray/accel        geometry_msgs/AccelStamped  commanded tray acceleration [a; alpha], frame 'world'
  /diagnostics       diagnostic_msgs/DiagnosticArray  ~1 Hz and on change: status (idle | moving |
                                                reached | halted-stale-state | halted-limit |
                                                rejected-goal), reason, last_rejection, loop rate,
                                                step time median / p95 [ms]
Services:
  ~/enable           std_srvs/SetBool   false: brake to rest and stay idle; true: wait for a goal
Parameters (--ros-args -p NAME:=VALUE, or --params-file config/controller.yaml):
  controller         controller name of config/controllers/ or a YAML path (default 'mpc-friction')
  model              value-ensemble model path for CV-MPC, empty = shipped default (ignored by mpc-*)
  object             the object the friction model believes (default 'cube')
  mu                 friction coefficient it believes; <= 0: the object's own (default 0.0)
  rate               [Hz] control rate (default 50)
  sync               step once per joint state with a new stamp instead of a timer (default false)
  stale_timeout      [s] joint states older than this (stamp vs node clock) are stale (default 0.05;
                     real time only: in sync mode the simulation clock moves with the commands)
  receive_timeout    [s] steady time without a joint state after which they are stale (default 0.25)
  brake_acceleration_scale  fraction of the acceleration limits for a halt's stop (default 0.25)
  world_frame        frame goals must be in (default 'world')
  device             torch device (default 'cpu')
  torch_threads      torch intra-op threads (default 1)
  use_sim_time       standard ROS parameter: true with sim_bridge (its /clock stamps everything)
"""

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


class ControlLoop:
    """The controller node's logic without ROS: goals, enable, staleness, braking, status.

    Args:
        controller: a :class:`~cvmpc_ros.control.controller.WaiterController`.
        cfg: timeouts, mode and tolerances.
    """

    def __init__(self, controller: Any, cfg: LoopConfig):
        import torch

        from cvmpc_ros.robot.kinematics import TrayKinematics

        self.ctl = controller
        self.cfg = cfg
        self._torch = torch
        self.kin = TrayKinematics(controller.panda, dtype=torch.float64)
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
        self.epoch = 0  #: incremented by every halt and disable (invalidates commands computed ahead)
        self.stats = _Stats()

    # ------------------------------------------------------------ status
    @property
    def status(self) -> str:
        return REJECTED_GOAL if self.rejected_flag else self.motion

    def _set_motion(self, motion: str, reason: str) -> None:
        if motion != self.motion:
            self.rejected_flag = False
            if motion in (HALTED_STALE, HALTED_LIMIT):
                self.epoch += 1
        self.motion, self.reason = motion, reason

    # ------------------------------------------------------------ computing one period ahead
    def snapshot(self) -> tuple[int, Any, Any, np.ndarray, Any]:
        """What a step changes in the command stream (target, safety filter memory), to undo an unsent one."""
        ctl = self.ctl
        return (self.epoch, None if ctl.q_target is None else ctl.q_target.copy(),
                None if ctl.dq_target is None else ctl.dq_target.copy(), ctl.safety.ddq_prev.copy(), ctl.safety.last)

    def still_valid(self, snap: tuple[int, Any, Any, np.ndarray, Any], now: float, t_steady: float) -> bool:
        """Whether a command computed after ``snap`` may still be sent: fresh states, no halt or disable since."""
        return not self.check(now, t_steady) and snap[0] == self.epoch

    def restore(self, snap: tuple[int, Any, Any, np.ndarray, Any]) -> None:
        """Undo the target update of a computed command that is not sent."""
        _, self.ctl.q_target, self.ctl.dq_target, self.ctl.safety.ddq_prev, self.ctl.safety.last = snap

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
            self.epoch += 1
            self.goal = self.new_goal = None
            if not self.halted:
                self._set_motion(IDLE, "disabled through ~/enable")
            return "disabled: braking to rest, goals are rejected"
        if self.motion == IDLE:
            self.reason = "enabled: waiting for a goal"
        return "enabled: waiting for a goal"

    # ------------------------------------------------------------ staleness
    def stale_reason(self, now: float, t_steady: float) -> str:
        """'' when the newest joint state is usable at node-clock time ``now``, else why not."""
        c = self.cfg
        if self.bad_state is not None:
            return f"invalid joint state: {self.bad_state[0]}"
        s = self.latest
        if s is None:
            return "no joint state received"
        age = now - s.stamp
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
        torch = self._torch
        st = self.kin(torch.from_numpy(np.ascontiguousarray(q)), torch.from_numpy(np.ascontiguousarray(dq)),
                      torch.from_numpy(np.ascontiguousarray(ddq)))
        self._last_tick = Tick(q=q, dq=dq, ddq=ddq, p=st.p.numpy(), R=st.R.numpy(), v=st.v.numpy(), w=st.w.numpy(),
                               a=st.a.numpy(), alpha=st.alpha.numpy(), stepped=stepped, step_ms=step_ms)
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
        values: dict[str, object] = {
            "status": status,
            "reason": self.reason,
            "last_rejection": self.last_rejection,
            "loop_rate_hz": self.loop_rate(t_steady),
            "step_ms_median": float(np.median(steps)) if steps.size else 0.0,
            "step_ms_p95": float(np.percentile(steps, 95)) if steps.size else 0.0,
            "step_ms_max": float(steps.max()) if steps.size else 0.0,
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
        }
        why = self.last_rejection if status == REJECTED_GOAL else self.reason
        message = f"{status}: {why}" if why else status
        return level, message, values


def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(
        prog="controller", description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    return parser.parse_args(remove_ros_args(["controller", *argv])[1:])


def _warm_up(ctl: Any, steps: int = 3) -> None:
    """A few MPC steps from the 'center' start so the first real step is not slow; then forget them."""
    q0 = ctl.panda.config.home_q("center")
    import torch

    ctl.reset(q0)
    p0 = ctl.kin.pose(torch.as_tensor(q0, dtype=ctl.dtype, device=ctl.device))[0]
    p0 = p0.detach().cpu().numpy().astype(np.float64)
    lo, hi = np.array(ctl.workspace.lower), np.array(ctl.workspace.upper)
    ctl.set_goal(np.clip(p0 + np.array([0.05, 0.05, 0.0]), lo, hi))
    for _ in range(steps):
        ctl.step(ctl.q_target, ctl.dq_target)
    ctl.q_target = ctl.dq_target = ctl.goal = None
    ctl.mppi.reset()
    ctl.safety.reset()


def _run_node(args: argparse.Namespace, ros_argv: list[str]) -> int:
    import rclpy
    import torch
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    from rclpy.clock import Clock, ClockType
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import JointState
    from std_srvs.srv import SetBool
    from trajectory_msgs.msg import JointTrajectory

    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.errors import CvmpcError
    from cvmpc_ros.nodes.conversions import (
        joint_state_to_arrays,
        pose_stamped_to_arrays,
        rotation_to_quat_wxyz,
        sec_to_time,
        to_accel_stamped,
        to_diagnostic_array,
        to_joint_trajectory,
        to_pose_stamped,
        to_twist_stamped,
    )

    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

    class ControllerNode(Node):
        def __init__(self) -> None:
            super().__init__("controller")

            def desc(text: str, lo: float | None = None) -> ParameterDescriptor:
                d = ParameterDescriptor(description=text)
                if lo is not None:
                    d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=1e9)]
                return d

            def p(name: str, default: Any, text: str, lo: float | None = None) -> Any:
                return self.declare_parameter(name, default, desc(text, lo)).value

            name = str(p("controller", "mpc-friction", "controller name of config/controllers/ or a YAML path"))
            self.model_path = str(p("model", "", "value-ensemble model path (CV-MPC), empty = shipped default"))
            obj = str(p("object", "cube", "the object the controller believes (name or YAML path)"))
            mu = float(p("mu", 0.0, "believed friction coefficient; <= 0: the object's own"))
            self.rate = float(p("rate", 50.0, "[Hz] control rate", 1e-3))
            sync = bool(p("sync", False, "step once per joint state with a new stamp (lockstep)"))
            stale = float(p("stale_timeout", 0.05, "[s] joint-state stamp age beyond which it is stale", 0.0))
            recv = float(p("receive_timeout", 0.25, "[s] steady time without a joint state: stale", 0.0))
            brake = float(p("brake_acceleration_scale", 0.25, "fraction of the acceleration limits to stop", 1e-3))
            self.world_frame = str(p("world_frame", "world", "frame goals must be in"))
            device = str(p("device", "cpu", "torch device"))
            threads_desc = ParameterDescriptor(description="torch intra-op threads")
            threads_desc.integer_range = [IntegerRange(from_value=1, to_value=256, step=1)]
            threads = int(self.declare_parameter("torch_threads", 1, threads_desc).value)

            torch.set_num_threads(threads)
            from cvmpc_ros.control.spec import load_controller_spec

            has_values = load_controller_spec(name).value_ensemble is not None
            self.ctl = make_controller(name, obj, mu=mu if mu > 0.0 else None, device=device,
                                       model=(self.model_path or None) if has_values else None)
            if self.model_path and not has_values:
                self.get_logger().info(f"parameter model '{self.model_path}' is ignored by controller '{name}'")
            dt = self.ctl.dt
            if abs(1.0 / self.rate - dt) > 1e-9:
                self.get_logger().warning(
                    f"rate {self.rate:g} Hz differs from the controller's control period {dt:g} s: "
                    f"commands are integrated over {dt:g} s but published every {1.0 / self.rate:g} s")
            _warm_up(self.ctl)
            self.names = list(self.ctl.panda.config.joint_names)
            self.loop = ControlLoop(self.ctl, LoopConfig(stale_timeout=stale, receive_timeout=recv, sync=sync,
                                                         world_frame=self.world_frame,
                                                         brake_acceleration_scale=min(brake, 1.0)))
            self.steady = Clock(clock_type=ClockType.STEADY_TIME)

            self.pub_cmd = self.create_publisher(JointTrajectory, "joint_command", reliable)
            self.pub_pose = self.create_publisher(PoseStamped, "/tray/pose", reliable)
            self.pub_twist = self.create_publisher(TwistStamped, "/tray/twist", reliable)
            self.pub_accel = self.create_publisher(AccelStamped, "/tray/accel", reliable)
            self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", reliable)
            # Sensor-data QoS (best effort) matches reliable and best-effort drivers alike, with depth 1:
            # only the newest state matters, and a deeper queue would hand a step that ran long a
            # backlog of old states (stale by their stamps). Lockstep needs every state (a lost one
            # would stall the simulation), so sync subscribes reliably.
            js_qos = reliable if sync else QoSProfile(
                depth=1, reliability=qos_profile_sensor_data.reliability,
                durability=qos_profile_sensor_data.durability, history=qos_profile_sensor_data.history)
            self.create_subscription(JointState, "/joint_states", self.on_joint_state, js_qos)
            self.create_subscription(PoseStamped, "/goal_pose", self.on_goal, reliable)
            self.create_service(SetBool, "~/enable", self.on_enable)
            self.create_timer(1.0, self.publish_diagnostics, clock=self.steady)
            if sync:
                self.create_timer(0.05, self.on_watchdog, clock=self.steady)
            else:
                self.create_timer(1.0 / self.rate, self.on_timer, clock=self.steady)
            self._last_status = ""
            self.pending: tuple[Tick, Any] | None = None  #: real time: the next command, computed ahead
            self.get_logger().info(
                f"controller '{name}' believing '{obj}'{f' mu {mu:g}' if mu > 0 else ''}, "
                f"{'sync (a step per joint state)' if sync else f'{self.rate:g} Hz timer'}, "
                f"stale_timeout {stale:g} s, torch {device} x{threads}")

        # ------------------------------------------------------------ helpers
        def t_now(self) -> float:
            return self.get_clock().now().nanoseconds * 1e-9

        def t_steady(self) -> float:
            return self.steady.now().nanoseconds * 1e-9

        def control(self) -> None:
            try:
                tk = self.loop.tick(self.t_now(), self.t_steady())
                if tk is not None:
                    self.publish(tk)
            except Exception as exc:  # keep the node alive: no command this period (the robot brakes)
                self.get_logger().error(f"control step failed, nothing published: {exc!r}",
                                        throttle_duration_sec=1.0)
            self.status_changed()

        def publish(self, tk: Tick) -> None:
            # never publish a non-finite value: the loop guarantees it, this asserts it
            for x in (tk.q, tk.dq, tk.ddq, tk.p, tk.R, tk.v, tk.w, tk.a, tk.alpha):
                assert np.all(np.isfinite(x)), "non-finite command"
            t = max(self.t_now(), 0.0)
            if self.loop.cfg.sync and self.loop.latest is not None:
                # lockstep: the command answers the newest state, at its simulation time (the /clock
                # message of that step may not have been processed yet)
                t = self.loop.latest.stamp
            stamp = sec_to_time(max(t, 0.0))
            self.pub_cmd.publish(to_joint_trajectory(tk.q, tk.dq, tk.ddq, self.names, stamp=stamp,
                                                     time_from_start=1.0 / self.rate))
            self.loop.published(self.t_steady(), tk)
            wf = self.world_frame
            self.pub_pose.publish(to_pose_stamped(tk.p, rotation_to_quat_wxyz(tk.R), wf, stamp))
            self.pub_twist.publish(to_twist_stamped(tk.v, tk.w, wf, stamp))
            self.pub_accel.publish(to_accel_stamped(tk.a, tk.alpha, wf, stamp))

        def status_changed(self) -> bool:
            """Log and publish the diagnostics when the status changed; whether it did."""
            st = self.loop.status
            if st == self._last_status:
                return False
            self._last_status = st
            log = self.get_logger()
            text = f"status {st}: {self.loop.reason if st != REJECTED_GOAL else self.loop.last_rejection}"
            if st in (HALTED_STALE, HALTED_LIMIT):
                log.warning(text)
            elif st != REJECTED_GOAL:  # rejections are logged (throttled) where they happen
                log.info(text)
            self.publish_diagnostics()
            return True

        # ------------------------------------------------------------ callbacks
        def on_joint_state(self, msg: JointState) -> None:
            t = self.t_steady()
            if not any(n in self.names for n in msg.name):
                return  # not this arm's state (e.g. a gripper's)
            try:
                q, dq, stamp = joint_state_to_arrays(msg, self.names)
            except CvmpcError as exc:
                self.loop.on_bad_joint_state(str(exc), t)
                self.get_logger().warning(f"invalid joint state: {exc}", throttle_duration_sec=2.0)
                new = True
            else:
                new = self.loop.last_answered is None or stamp != self.loop.last_answered
                self.loop.on_joint_state(q, dq, stamp, t)
            if not self.loop.cfg.sync:
                return  # the timer steps
            if new and self.loop.active():
                self.control()  # answer each new stamp once
            else:
                self.loop.check(self.t_now(), t)
                self.status_changed()

        def on_goal(self, msg: PoseStamped) -> None:
            try:
                pos, _quat, frame, _ = pose_stamped_to_arrays(msg)
            except CvmpcError as exc:
                why = f"goal dropped: {exc}"
                self.loop.reject(why)
            else:
                why = self.loop.on_goal(pos, frame)
            if why:
                self.get_logger().warning(f"goal rejected: {why}", throttle_duration_sec=1.0)
                if not self.status_changed():
                    self.publish_diagnostics()  # every rejection is reported at once
                return
            self.get_logger().info(f"goal {np.round(pos, 3).tolist()} m accepted")
            if self.loop.cfg.sync and self.loop.latest is not None and self.loop.awaiting_since is None:
                self.control()  # answer the waiting state now (the bridge is waiting for us)

        def on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
            response.message = self.loop.set_enabled(bool(request.data))
            response.success = True
            self.get_logger().info(response.message)
            if self.loop.cfg.sync and not request.data and self.loop.latest is not None \
                    and self.loop.awaiting_since is None:
                self.control()
            self.status_changed()
            return response

        def on_timer(self) -> None:
            """Real time: publish the command computed in the previous tick (fixed output timing,
            whatever the step's duration), then compute the next one. A computed command is sent
            only if the states are still fresh and nothing halted or disabled the loop since;
            otherwise it is undone and the loop's answer (a brake) goes out at once."""
            now, ts = self.t_now(), self.t_steady()
            try:
                pending, self.pending = self.pending, None
                if pending is not None and self.loop.still_valid(pending[1], now, ts):
                    self.publish(pending[0])
                else:
                    if pending is not None:
                        self.loop.restore(pending[1])
                    tk = self.loop.tick(now, ts)
                    if tk is not None:
                        self.publish(tk)
                snap = self.loop.snapshot()
                tk = self.loop.tick(now, ts)
                self.pending = None if tk is None else (tk, snap)
            except Exception as exc:  # keep the node alive: no command this period (the robot brakes)
                self.pending = None
                self.get_logger().error(f"control step failed, nothing published: {exc!r}",
                                        throttle_duration_sec=1.0)
            self.status_changed()

        def on_watchdog(self) -> None:
            self.loop.check(self.t_now(), self.t_steady())
            self.status_changed()

        def publish_diagnostics(self) -> None:
            level, message, values = self.loop.diagnostics(self.t_steady())
            values = {"controller": self.ctl.spec.name, **values}
            self.pub_diag.publish(to_diagnostic_array(
                f"{self.get_name()}: waiter controller", level, message, values,
                stamp=sec_to_time(max(self.t_now(), 0.0)), hardware_id="panda"))

    rclpy.init(args=ros_argv)
    node: Node | None = None
    try:
        node = ControllerNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except CvmpcError as exc:
        print(f"controller: {exc}", file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``ros2 run cvmpc_ros controller`` / ``python -m cvmpc_ros.nodes.controller_node``).

    Args:
        argv: command-line arguments without the program name (default ``sys.argv[1:]``),
            ROS arguments (``--ros-args ...``) included.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parse_args(argv)  # --help exits here, before rclpy.init
    return _run_node(args, ["controller", *argv])


if __name__ == "__main__":
    sys.exit(main())
