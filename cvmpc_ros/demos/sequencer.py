"""The demonstrator's episode sequencing, ROS-free: what the ``demonstrator`` node does, in order.

:class:`Sequencer` runs the episodes through a :class:`DemoPort` — the node's service calls, goal
publisher and executor — and is fed the node's callbacks (tray poses, slip readings, joint states,
the controller's status, the operator's services). Two sources (:attr:`DemonstratorConfig.source`):

``sim``: per episode it disables the controller and waits until the tray is at rest (a reset in the
middle of braking would let the controller brake towards the old target), sets the recorder's
metadata, resets the simulator, starts the bag, enables the controller, publishes the goal and
judges the outcome from the ground truth (``/sim/tray_pose``, ``/sim/slip``); a slip is marked in
the bag (``/recorder/mark_slip``) as an operator would.

``operator`` (the real robot, no simulator): per episode it homes the arm *through the controller*
(the home position as a goal, judged reached from forward kinematics of the measured joint states),
waits until the operator confirms the object is placed (``~/object_placed``), starts the bag,
publishes the goal and judges reaching from the joint states; a slip comes only from the operator
(``~/mark_slip``), also ``slip_grace`` seconds after the goal was reached (a human reacts late),
and is forwarded to ``/recorder/mark_slip`` at once, so the bag's ``slip`` event is stamped when
the operator pressed (``cvmpc label --source operator --reaction-delay S`` moves it back by the
operator's reaction time).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from cvmpc_ros.demos.monitor import REACHED, SLIP, STALLED, TIMEOUT, EpisodeMonitor, tray_speed
from cvmpc_ros.errors import ConfigError, CvmpcError
from cvmpc_ros.evaluation.metrics import GOAL_TOLERANCE, REST_TOLERANCE, SLIP_LIMIT

SOURCES = ("sim", "operator")


class DemoAbort(CvmpcError):
    """A required service is missing or failed, or the arm could not be homed."""


@dataclass(frozen=True)
class DemonstratorConfig:
    """The demonstrator node's parameters (``config/demonstrator.yaml``)."""

    source: str = "sim"  #: 'sim' (ground truth, ~/reset) or 'operator' (real robot)
    episodes: int = 1
    seed: int = 0  #: goals = those of 'cvmpc eval --seed'
    start: str = "center"
    object: str = "cube"  #: metadata
    controller: str = "mpc-friction"  #: metadata
    robot: str = "panda"  #: robot profile (operator: forward kinematics, home)
    time_limit: float = 8.0  #: [s] robot time per episode
    goal_tolerance: float = GOAL_TOLERANCE  #: [m] the episode judge's (evaluation.metrics)
    rest_tolerance: float = REST_TOLERANCE  #: [-] ||[v; w]|| (m/s, rad/s)
    settle_steps: int = 5
    slip_limit: float = SLIP_LIMIT  #: [m] sim: ground-truth slip that ends an episode
    mark_slip: bool = True  #: sim: mark a ground-truth slip in the bag
    wall_time_limit: float = 0.0  #: [s] per episode; <= 0: 10 x time_limit + 30
    service_timeout: float = 30.0  #: [s]
    home_position: tuple[float, ...] = ()  #: [m] operator: () = the tray of the start configuration
    home_time_limit: float = 20.0  #: [s] operator: robot time to reach home
    place_timeout: float = 0.0  #: [s] operator: wall time to wait for ~/object_placed; <= 0: for ever
    slip_grace: float = 1.0  #: [s] operator: wall time a mark is still taken after reached / timeout
    judge_period: float = 0.02  #: [s] operator: stamp time between judged joint states

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ConfigError(f"source must be one of {', '.join(SOURCES)}, got '{self.source}'", field="source")
        if self.episodes < 1:
            raise ConfigError(f"episodes must be >= 1, got {self.episodes}", field="episodes")
        if self.settle_steps < 1:
            raise ConfigError(f"settle_steps must be >= 1, got {self.settle_steps}", field="settle_steps")
        for name in ("time_limit", "goal_tolerance", "rest_tolerance", "slip_limit", "service_timeout",
                     "home_time_limit"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f"{name} must be > 0, got {v}", field=name)
        for name in ("slip_grace", "judge_period"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ConfigError(f"{name} must be >= 0, got {v}", field=name)

    @classmethod
    def from_parameters(cls, p: Callable[[str, Any], Any]) -> DemonstratorConfig:
        """From a node's parameters, declared through ``p(name, default)`` with this class's
        defaults (``home_position``: default None, a double array unset unless given).

        Raises:
            ConfigError: an invalid value (see ``__post_init__``).
        """
        d = cls()
        kw: dict[str, Any] = {}
        for f in d.__dataclass_fields__:
            default = getattr(d, f)
            if f == "home_position":
                kw[f] = tuple(float(x) for x in (p(f, None) or ()))
            else:
                kw[f] = type(default)(p(f, default))
        return cls(**kw)

    @property
    def wall_limit(self) -> float:
        """[s] wall time per episode before it counts as stalled."""
        return self.wall_time_limit if self.wall_time_limit > 0.0 else 10.0 * self.time_limit + 30.0

    def monitor(self, goal: np.ndarray, time_limit: float | None = None) -> EpisodeMonitor:
        return EpisodeMonitor(goal, self.goal_tolerance, self.rest_tolerance, self.slip_limit,
                              self.time_limit if time_limit is None else time_limit, self.settle_steps)


class DemoPort(Protocol):
    """What the sequencer needs from the graph (the node implements it with rclpy)."""

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        """Process callbacks until ``cond()`` or ``timeout`` [s] wall time; whether ``cond()``."""

    def monotonic(self) -> float: ...
    def enable_controller(self, on: bool) -> None: ...
    def set_metadata(self, fields: dict[str, str]) -> None: ...
    def reset_sim(self) -> str: ...
    def start_episode(self) -> str: ...
    def stop_episode(self) -> str: ...
    def mark_slip(self) -> bool: ...
    def publish_goal(self, goal: np.ndarray) -> None: ...
    def info(self, text: str) -> None: ...
    def warning(self, text: str) -> None: ...


class RestTracker:
    """Sim: whether the tray is at rest, from fresh ground-truth poses (wall times from ``clock``)."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self.last: tuple[float, np.ndarray, np.ndarray] | None = None
        self.last_wall = -math.inf  #: [s] arrival of the newest fresh pose
        self.speed = math.inf
        self.n_fresh = 0  #: poses with a new stamp

    def on_tray(self, t: float, p: np.ndarray, quat: np.ndarray) -> None:
        prev = self.last
        if prev is None or t > prev[0] + 1e-9:
            self.last, self.last_wall = (t, np.asarray(p), np.asarray(quat)), self.clock()
            self.n_fresh += 1
            if prev is not None:
                self.speed = tray_speed(t - prev[0], prev[1], prev[2], p, quat)


class Sequencer:
    """Runs the episodes of ``cfg`` through ``port`` (see the module docstring).

    Args:
        judge: operator mode: (t, q, dq) -> (tray p, speed) or None
            (:class:`~cvmpc_ros.demos.operator.TrayJudge`).
        home: operator mode: the home tray position [m].
    """

    def __init__(self, cfg: DemonstratorConfig, port: DemoPort, judge: Any = None,
                 home: np.ndarray | None = None) -> None:
        if cfg.source == "operator" and (judge is None or home is None):
            raise ConfigError("source 'operator' needs the robot model (judge) and a home position", field="source")
        self.cfg, self.port, self.judge, self.home = cfg, port, judge, home
        self.monitor: EpisodeMonitor | None = None
        self.rest = RestTracker(port.monotonic)
        self.phase = "starting"  #: starting | homing | placing | running | done
        self.placed = False
        self.index = 0  #: the running episode (0-based)

    # ------------------------------------------------------------ the node's callbacks
    def on_tray(self, t: float, p: np.ndarray, quat: np.ndarray) -> None:
        self.rest.on_tray(t, p, quat)
        if self.monitor is not None and self.cfg.source == "sim":
            self.monitor.on_tray(t, p, quat)

    def on_slip(self, slip: float) -> None:
        if self.monitor is not None and self.cfg.source == "sim":
            self.monitor.on_slip(slip)

    def on_joint_state(self, t: float, q: np.ndarray, dq: np.ndarray) -> None:
        if self.monitor is None or self.judge is None:
            return
        tray = self.judge(t, q, dq)
        if tray is not None:
            self.monitor.on_tray_state(t, tray[0], tray[1])

    def on_controller(self, status: str, reason: str = "") -> None:
        if self.monitor is not None:
            self.monitor.on_controller(status, reason)

    def on_diagnostics(self, name: str, values: dict[str, str]) -> None:
        """One status of ``/diagnostics``: the controller's (``... waiter controller``) status and reason."""
        if "status" in values and name.endswith("waiter controller"):
            why = values.get("last_rejection" if values["status"] == "rejected-goal" else "reason", "")
            self.on_controller(values["status"], why)

    def on_object_placed(self) -> tuple[bool, str]:
        """The operator's ``~/object_placed``: (success, message)."""
        if self.phase != "placing":
            return False, f"not waiting for the object (phase: {self.phase})"
        self.placed = True
        return True, f"episode {self.index + 1}/{self.cfg.episodes} starts"

    def on_mark_slip(self) -> tuple[bool, str]:
        """The operator's ``~/mark_slip``: (success, message)."""
        mon = self.monitor
        if self.cfg.source != "operator":
            return False, "source is 'sim': slips come from the simulator's ground truth"
        if self.phase != "running" or mon is None:
            return False, f"no episode is running (phase: {self.phase})"
        if not mon.on_mark():
            return False, f"episode {self.index + 1} is marked already or ending"
        return True, f"slip marked: episode {self.index + 1}/{self.cfg.episodes} ends"

    # ------------------------------------------------------------ episodes
    def goals(self) -> list[np.ndarray]:
        """The goals of ``cvmpc eval`` / ``cvmpc collect`` with the same seed and start."""
        from cvmpc_ros.evaluation.runner import EvalConfig, episode_goals

        c = self.cfg
        return episode_goals(EvalConfig(controller=c.controller, object=c.object, episodes=c.episodes, seed=c.seed,
                                        start=c.start))

    def run(self, goals: list[np.ndarray]) -> dict[str, int]:
        """Every episode; the count of each outcome."""
        outcomes: dict[str, int] = {}
        for i, goal in enumerate(goals):
            self.index = i
            out = self.episode_sim(goal) if self.cfg.source == "sim" else self.episode_operator(goal)
            outcomes[out] = outcomes.get(out, 0) + 1
        self.phase = "done"
        summary = ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items()))
        self.port.info(f"{len(goals)} episodes done: {summary}")
        return outcomes

    def metadata(self, goal: np.ndarray) -> dict[str, str]:
        c = self.cfg
        return {"object": c.object, "seed": str(c.seed), "start": c.start, "goal": str([float(x) for x in goal]),
                "source": c.source, "controller": c.controller}

    def wait_at_rest(self, timeout: float = 10.0, quiet: float = 0.5) -> None:
        """Until the tray is at rest (two fresh poses) or no fresh pose came for ``quiet`` s (a
        lockstep simulation that nobody commands)."""
        n0, r = self.rest.n_fresh, self.rest

        def settled() -> bool:
            if r.n_fresh >= n0 + 2 and r.speed < self.cfg.rest_tolerance:
                return True
            return self.port.monotonic() - r.last_wall > quiet

        if not self.port.spin_until(settled, timeout):
            self.port.warning(f"the tray is not at rest after {timeout:g} s; resetting anyway")

    def watch(self, mon: EpisodeMonitor, goal: np.ndarray) -> EpisodeMonitor:
        """Publish the goal and wait for the outcome (STALLED after the wall-time limit)."""
        self.monitor = mon
        self.port.publish_goal(goal)
        if not self.port.spin_until(lambda: bool(mon.outcome), self.cfg.wall_limit):
            mon.outcome = STALLED
        return mon

    def episode_sim(self, goal: np.ndarray) -> str:
        p = self.port
        self.monitor = None
        p.enable_controller(False)
        self.wait_at_rest()
        p.set_metadata(self.metadata(goal))
        p.reset_sim()
        bag = p.start_episode()
        p.spin_until(lambda: False, 0.05)  # let the reset's last state go by before watching
        p.enable_controller(True)
        self.phase = "running"
        mon = self.watch(self.cfg.monitor(goal), goal)
        self.monitor = None
        marked = ""
        if mon.outcome == SLIP and self.cfg.mark_slip:
            marked = ", slip marked" if p.mark_slip() else ""
        return self.finish(mon, goal, bag, marked)

    def home_arm(self) -> None:
        """Drive the tray to the home position through the controller.

        Raises:
            DemoAbort: it did not get there (timeout, halted, rejected, stalled).
        """
        assert self.home is not None
        self.phase = "homing"
        self.port.enable_controller(True)
        mon = self.watch(self.cfg.monitor(self.home, self.cfg.home_time_limit), self.home)
        self.monitor = None
        if mon.outcome != REACHED:
            why = f" ({mon.reason})" if mon.reason else ""
            raise DemoAbort(f"homing to {np.round(self.home, 3).tolist()} m failed: {mon.outcome} after "
                            f"{mon.elapsed:.1f} s, {mon.dist * 1e3:.0f} mm away{why} (outside the controller's "
                            "workspace? set home_position)")

    def wait_placed(self) -> None:
        c, p = self.cfg, self.port
        self.placed = False
        self.phase = "placing"
        p.info(f"episode {self.index + 1}/{c.episodes}: the arm is home; place the object on the tray and confirm "
               "with ~/object_placed ('cvmpc mark-slip --placed')")
        timeout = c.place_timeout if c.place_timeout > 0.0 else math.inf
        t_end = p.monotonic() + timeout
        while not self.placed:
            left = t_end - p.monotonic()
            if left <= 0.0:
                raise DemoAbort(f"no ~/object_placed within place_timeout {c.place_timeout:g} s")
            if not p.spin_until(lambda: self.placed, min(left, 30.0)) and not self.placed and left > 30.0:
                p.info("still waiting for ~/object_placed")

    def episode_operator(self, goal: np.ndarray) -> str:
        p = self.port
        self.monitor = None
        self.home_arm()
        p.set_metadata(self.metadata(goal))
        self.wait_placed()
        bag = p.start_episode()
        self.phase = "running"
        mon = self.watch(self.cfg.monitor(goal), goal)
        if mon.outcome in (REACHED, TIMEOUT) and self.cfg.slip_grace > 0.0:
            p.spin_until(lambda: mon.marked, self.cfg.slip_grace)  # a late mark still counts
        mon.close()
        self.monitor = None
        self.phase = "stopping"
        marked = ""
        if mon.marked:
            marked = ", slip marked" if p.mark_slip() else ", the recorder refused the mark"
        return self.finish(mon, goal, bag, marked)

    def finish(self, mon: EpisodeMonitor, goal: np.ndarray, bag: str, marked: str) -> str:
        stopped = self.port.stop_episode()
        slip = f"max slip {mon.slip_max * 1e3:.1f} mm" if self.cfg.source == "sim" else "slip by the operator"
        if self.cfg.source == "operator" and not mon.marked:
            slip = "no slip marked"
        self.port.info(
            f"episode {self.index + 1}/{self.cfg.episodes}: {mon.outcome} after {mon.time_s:.2f} s, goal "
            f"{np.round(goal, 3).tolist()}, distance {mon.dist * 1e3:.1f} mm, {slip}{marked}"
            f"{f' ({mon.reason})' if mon.reason else ''} -> {stopped or bag}")
        return mon.outcome
