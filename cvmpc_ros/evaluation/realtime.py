"""The real-time bench's logic, ROS-free (``cvmpc bench-realtime``; its DDS side is
:mod:`cvmpc_ros.nodes.realtime_bench`): its configuration and the node commands it starts, the
judgement of each goal from the measured joint states and the object's ground truth
(:class:`GoalWatch`, as the lockstep :func:`~cvmpc_ros.evaluation.sequence.run_goal_sequence`
judges), the bookkeeping of everything the bench's subscriptions see (:class:`BenchLog`: command
arrivals, diagnostics, slips, the goal running and when it is over) and the statistics of the
measured window (command periods, 10 s windows, counters, CPU shares).

Every time is an argument (``perf_counter`` seconds unless said otherwise), so all of it runs on a
fake clock in the tests.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cvmpc_ros.errors import InputError
from cvmpc_ros.evaluation.metrics import Settling

PERIOD_LIMIT_MS = 22.0  #: [ms] a command period above this is late (the issue's target for p95)
HALTED = ("halted-stale-state", "halted-limit")
#: the nodes whose /diagnostics the bench reads, by the name of their status
DIAG_NAMES = {"controller": "controller: waiter controller", "sim_bridge": "sim_bridge: simulated robot",
              "command_relay": "command_relay: network"}
WINDOW_S = 10.0  #: [s] the windows of the per-window figures


@dataclass(frozen=True)
class BenchConfig:
    """``cvmpc bench-realtime``'s options (the CLI's names with ``_``)."""

    goals: int = 10
    seed: int = 0
    goal_timeout: float = 10.0  #: [s] the next goal after this long at the latest (the lockstep limit too)
    settle_steps: int = 5  #: control periods at rest at the goal that count as reached
    controller: str = "mpc-friction"
    object: str = "cube"
    robot: str = "panda"  #: robot profile: a name of config/robots/ or a YAML path
    relay: bool = False  #: command_relay between controller and bridge
    relay_delay: float = 0.008  #: [s] the relay's largest random delay
    relay_drop: int = 5  #: the relay drops every n-th message (0: none)
    lockstep: bool = True  #: run the lockstep reference
    torch_threads: int = 1
    #: [s] the controller's ``step_budget`` parameter (0: every MPPI iteration; the lockstep
    #: reference always runs every iteration); None: the params file's (``controller.yaml``),
    #: which the bench fills in before it starts the nodes
    step_budget: float | None = None
    domain: int = 0  #: ROS_DOMAIN_ID
    startup_timeout: float = 90.0  #: [s] wait for the first commands
    pin: str = "auto"  #: 'auto' or 'off' (:func:`cpu_split`)

    def __post_init__(self) -> None:
        if self.goals < 1 or self.goal_timeout <= 0 or self.settle_steps < 1:
            raise InputError("--goals and --settle-steps must be >= 1, --goal-timeout > 0")
        if self.relay and (self.relay_delay < 0 or self.relay_drop < 0):
            raise InputError("--relay-delay and --relay-drop must be >= 0")
        if self.step_budget is not None and not self.step_budget >= 0.0:
            raise InputError(f"--step-budget must be >= 0 (0: none), got {self.step_budget}")
        if not 0 <= self.domain <= 232:
            raise InputError(f"--domain must be in 0..232, got {self.domain}")

    @classmethod
    def from_args(cls, args: Any, pid: int) -> BenchConfig:
        """From the CLI's namespace; no ``--domain``: 150 + ``pid`` % 50."""
        dom = args.domain if args.domain is not None else 150 + pid % 50
        return cls(goals=args.goals, seed=args.seed, goal_timeout=args.goal_timeout, settle_steps=args.settle_steps,
                   controller=str(args.controller), object=str(args.object), robot=str(getattr(args, "robot", "panda")),
                   relay=bool(args.relay), relay_delay=args.relay_delay, relay_drop=args.relay_drop,
                   lockstep=not args.no_lockstep, torch_threads=args.torch_threads,
                   step_budget=getattr(args, "step_budget", None), domain=dom,
                   startup_timeout=args.startup_timeout, pin=args.pin)

    @property
    def command_topic(self) -> str:
        """The controller's joint_command topic (remapped before the relay)."""
        return "joint_command_in" if self.relay else "joint_command"


def node_commands(cfg: BenchConfig, config_dir: Path, tracking: str,
                  command: Callable[[str], list[str]]) -> dict[str, list[str]]:
    """The command line of each node the bench starts, in start order (``command(name)``: the
    executable, :func:`cvmpc_ros.nodes.processes.node_command`). Both the bridge and the controller
    get the robot profile."""
    robot = ["-p", f"robot:={cfg.robot}"]
    out = {"sim_bridge": [*command("sim_bridge"), "--ros-args", "--params-file", str(config_dir / "sim_bridge.yaml"),
                          "-p", "sync:=false", "-p", f"object:={cfg.object}", "-p", f"tracking:={tracking}", *robot]}
    if cfg.relay:
        out["command_relay"] = [*command("command_relay"), "--ros-args", "-p", f"max_delay:={float(cfg.relay_delay)}",
                                "-p", f"drop_every:={int(cfg.relay_drop)}", "-p", f"seed:={cfg.seed}"]
    out["controller"] = [*command("controller"), "--ros-args", "--params-file", str(config_dir / "controller.yaml"),
                         "-p", "sync:=false", "-p", f"controller:={cfg.controller}", "-p", f"object:={cfg.object}",
                         "-p", f"torch_threads:={cfg.torch_threads}", *robot,
                         *([] if cfg.step_budget is None else ["-p", f"step_budget:={float(cfg.step_budget)}"]),
                         *(["-r", f"joint_command:={cfg.command_topic}"] if cfg.relay else [])]
    return out


def cpu_split(cpus: Sequence[int], pin: str) -> tuple[bool, set[int], set[int]]:
    """(pinned, the controller's CPUs, the others'): with ``pin`` 'auto' and >= 2 CPUs the controller
    gets the last one to itself, everything else shares the rest; else all share all."""
    on = pin == "auto" and len(cpus) >= 2
    return (True, {cpus[-1]}, set(cpus[:-1])) if on else (False, set(cpus), set(cpus))


def cpu_seconds(pid: int) -> float:
    """utime + stime of a live process [s] (Linux /proc), NaN if unavailable."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def machine_busy_seconds() -> float:
    """CPU seconds all cores have been busy since boot (Linux /proc/stat), NaN if unavailable."""
    try:
        v = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
        idle = v[3] + (v[4] if len(v) > 4 else 0)
        return (sum(v[:8]) - idle) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def self_cpu_seconds() -> float:
    t = os.times()
    return t.user + t.system


class CpuMeter:
    """CPU time of the node processes, this one and the rest of the machine over a window, as cores."""

    def __init__(self, pids: dict[str, int]):
        self.pids = pids
        self.cpu0 = {n: cpu_seconds(p) for n, p in pids.items()} | {"bench": self_cpu_seconds()}
        self.busy0 = machine_busy_seconds()

    def shares(self, wall: float) -> dict[str, float]:
        """[cores] per process since the start, ``wall`` [s] later, and 'other_processes'."""
        cpu = {n: (cpu_seconds(p) - self.cpu0[n]) / wall for n, p in self.pids.items()}
        cpu["bench"] = (self_cpu_seconds() - self.cpu0["bench"]) / wall
        cpu["other_processes"] = max((machine_busy_seconds() - self.busy0) / wall - sum(cpu.values()), 0.0)
        return cpu


def period_stats(arrivals: np.ndarray, limit_ms: float = PERIOD_LIMIT_MS) -> dict[str, float]:
    """Statistics of the periods [ms] between consecutive arrival times [s]."""
    per = np.diff(np.asarray(arrivals, dtype=np.float64)) * 1e3
    if per.size == 0:
        raise InputError("fewer than two joint_command messages arrived: nothing to measure")
    return {
        "n_periods": int(per.size),
        "median_ms": float(np.median(per)),
        "p95_ms": float(np.percentile(per, 95)),
        "p99_ms": float(np.percentile(per, 99)),
        "max_ms": float(per.max()),
        "mean_rate_hz": float(1e3 / per.mean()),
        "share_over_limit": float(np.mean(per > limit_ms)),
        "limit_ms": limit_ms,
    }


def diag_goal_is(values: dict[str, str], goal: Sequence[float] | np.ndarray, tol: float = 1e-4) -> bool:
    """Whether the controller's diagnostics ``values`` are about ``goal`` (its 'goal' entry, written
    with 6 significant digits)."""
    try:
        g = [float(x) for x in values.get("goal", "").split(",") if x.strip()]
    except ValueError:
        return False
    return len(g) == 3 and bool(np.all(np.abs(np.asarray(g) - np.asarray(goal, dtype=np.float64)) < tol))


@dataclass(eq=False)
class GoalWatch:
    """One goal of a real-time run judged from the measured joint states and the object's ground-truth
    pose, as :func:`~cvmpc_ros.evaluation.sequence.run_goal_sequence` judges the lockstep one (ROS-free:
    feed it the messages' contents).

    At the first joint state of every control period (stamps on the robot clock, periods counted from
    ``clock_start``) the tray's position and speed (Pinocchio, ``panda.tray_state``) count towards
    the ``settle_steps`` periods at rest within the goal tolerance; the slip is the largest distance of
    the object (in the tray frame) from where it was at the goal's start."""

    goal: np.ndarray  #: (3,) [m]
    panda: Any  #: the robot model (``tray_state``)
    t_start: float  #: [s] robot time the goal was sent (the newest joint state's stamp then)
    p_start: np.ndarray  #: (3,) [m] the object's position on the tray then
    period: float = 0.02
    clock_start: float = 1.0  #: [s] robot time of the simulator's reset (its periods start there)
    settle_steps: int = 5
    slip_max: float = 0.0  #: [m]
    settled: bool = False
    _k: int = -1
    dist: float = math.nan  #: [m] the tray's distance from the goal at the last period
    settling: Settling = field(init=False)  #: the at-rest streak (robot-clock times)

    def __post_init__(self) -> None:
        self.settling = Settling(self.settle_steps)

    @property
    def reached_at(self) -> float | None:
        """[s] robot time of the first period of the at-rest streak."""
        return self.settling.reached_at

    def on_joint_state(self, stamp: float, q: np.ndarray, dq: np.ndarray) -> None:
        k = math.floor((stamp - self.clock_start) / self.period + 1e-6)
        if k == self._k or stamp <= self.t_start or self.settled:
            return
        self._k = k
        st = self.panda.tray_state(np.asarray(q, dtype=np.float64), np.asarray(dq, dtype=np.float64), np.zeros(len(q)))
        self.dist = float(np.linalg.norm(st["p"] - self.goal))
        speed = math.hypot(float(np.linalg.norm(st["v"])), float(np.linalg.norm(st["w"])))
        self.settled = self.settling.update(self.dist, speed, stamp)

    def on_object_pose(self, stamp: float, p: np.ndarray) -> None:
        if stamp > self.t_start:
            self.slip_max = max(self.slip_max, float(np.linalg.norm(np.asarray(p) - self.p_start)))


@dataclass
class GoalRun:
    """One goal of the real-time run: its judgement and what the bench saw during it."""

    goal: list[float]
    watch: GoalWatch
    t_wall: float  #: perf_counter when sent
    slip0: float  #: /sim/slip when sent [m]
    slip_scalar_max: float = 0.0  #: max /sim/slip during the goal [m]
    status_reached_s: float | None = None  #: [s] wall time from sending to the controller's 'reached'
    outcome: str = ""  #: 'reached', 'timeout' or a halted status
    duration_s: float = 0.0  #: [s] wall time until the next goal was sent
    statuses: list[str] = field(default_factory=list)
    q_start: list[float] = field(default_factory=list)  #: [rad] the newest joint state when sent
    q_end: list[float] = field(default_factory=list)  #: [rad] the newest joint state when over

    @property
    def time_s(self) -> float | None:
        """[s] robot time from the goal's start to the first period of the at-rest streak (reached only)."""
        w = self.watch
        return (w.reached_at - w.t_start) if self.outcome == "reached" and w.reached_at else None


class BenchLog:
    """What the bench's subscriptions see (fed the messages' contents and the times they came) and
    the goal running; :meth:`start` marks the beginning of the measured window.

    Args:
        relay: a command_relay runs (its forwarded commands are timed too).
    """

    def __init__(self, relay: bool = False):
        self.relay = relay
        self.arrivals: dict[str, list[float]] = {"controller": [], "bridge": []}  #: middleware receipt times [s]
        self.callback_t: list[float] = []  #: [s] when this process's executor handed each controller message over
        self.diags: dict[str, list[tuple[float, dict[str, str]]]] = {k: [] for k in DIAG_NAMES}
        self.slips: list[tuple[float, float]] = []  #: (time, /sim/slip)
        self.obj_pose: tuple[float, np.ndarray] | None = None  #: the newest (stamp, position in the tray frame)
        self.js: tuple[float, np.ndarray, np.ndarray] | None = None  #: the newest (stamp, q, dq)
        self.current: GoalRun | None = None  #: the goal running
        self.runs: list[GoalRun] = []  #: the goals over
        self.t0 = math.nan  #: [s] start of the measured window
        self._i0: dict[str, int] = {}
        self._ic0 = 0
        self._n_diag0: dict[str, int] = {}

    # ------------------------------------------------------------ the streams
    def on_command(self, which: str, now: float, rx_ns: int = 0, system_now: float = 0.0) -> None:
        """A joint_command ('controller': the controller's, 'bridge': after the relay) handed over at
        ``now``; ``rx_ns`` [ns] the middleware's receipt time on the system clock (0: none) and
        ``system_now`` [s] that clock now. The receipt time is free of this process's own executor
        latency; ``now`` when the middleware gives none."""
        if which == "controller":
            self.callback_t.append(now)
        self.arrivals[which].append(now + (rx_ns * 1e-9 - system_now) if rx_ns > 0 else now)

    def on_diagnostics(self, who: str, values: dict[str, str], now: float) -> None:
        """A status of ``who`` (a key of :data:`DIAG_NAMES`); the controller's 'reached' for the
        goal running is timed."""
        self.diags[who].append((now, values))
        g = self.current
        if who == "controller" and g is not None:
            g.statuses.append(values.get("status", ""))
            if values.get("status") == "reached" and g.status_reached_s is None and diag_goal_is(values, g.goal):
                g.status_reached_s = now - g.t_wall

    def on_slip(self, now: float, slip: float) -> None:
        self.slips.append((now, slip))
        if self.current is not None:
            self.current.slip_scalar_max = max(self.current.slip_scalar_max, slip)

    def on_object_pose(self, stamp: float, p: np.ndarray) -> None:
        self.obj_pose = (stamp, p)
        if self.current is not None:
            self.current.watch.on_object_pose(stamp, p)

    def on_joint_state(self, stamp: float, q: np.ndarray, dq: np.ndarray) -> None:
        self.js = (stamp, q, dq)
        if self.current is not None:
            self.current.watch.on_joint_state(stamp, q, dq)

    def ready(self) -> bool:
        """Whether the controller commands (25 of them: it holds the start at 50 Hz before any goal),
        the relay forwards (10), and the bridge's state, ground truth and diagnostics came."""
        return (len(self.arrivals["controller"]) >= 25 and self.js is not None and self.obj_pose is not None
                and (not self.relay or len(self.arrivals["bridge"]) >= 10) and bool(self.diags["sim_bridge"]))

    # ------------------------------------------------------------ the goals
    def start(self, now: float) -> None:
        """The measured window starts (after :meth:`ready`)."""
        self.t0 = now
        self._i0 = {k: len(v) for k, v in self.arrivals.items()}
        self._ic0 = len(self.callback_t)
        self._n_diag0 = {k: len(v) for k, v in self.diags.items()}

    def start_goal(self, goal: Sequence[float] | np.ndarray, panda: Any, now: float, settle_steps: int = 5,
                   period: float = 0.02, clock_start: float = 1.0) -> GoalRun:
        """A goal sent at ``now`` (rounded to 0.1 mm, as sent), judged from the newest joint state on."""
        if self.js is None or self.obj_pose is None:
            raise InputError("no joint state or object pose yet: call start_goal after ready()")
        gl = [round(float(x), 4) for x in goal]
        watch = GoalWatch(np.array(gl), panda, t_start=self.js[0], p_start=self.obj_pose[1].copy(),
                          period=period, clock_start=clock_start, settle_steps=settle_steps)
        slip0 = self.slips[-1][1] if self.slips else 0.0
        self.current = GoalRun(goal=gl, watch=watch, t_wall=now, slip0=slip0, slip_scalar_max=slip0,
                               q_start=[float(x) for x in self.js[1]])
        return self.current

    def goal_over(self, now: float, timeout: float) -> bool:
        """Whether the goal running is over at ``now``: reached (the controller's 'reached' and the
        tray settled), halted (a halted status sent over 0.1 s after the goal) or ``timeout`` [s]
        old; then it is done (its outcome and duration set)."""
        g = self.current
        if g is None:
            return True
        age = now - g.t_wall
        c = self.diags["controller"]
        last = c[-1][1] if c else {}
        if g.status_reached_s is not None and g.watch.settled:
            g.outcome = "reached"
        elif last.get("status") in HALTED and c[-1][0] > g.t_wall + 0.1:
            g.outcome = last["status"]
        elif age > timeout:
            g.outcome = "timeout"
        if not g.outcome:
            return False
        g.duration_s = age
        assert self.js is not None  # start_goal needed one, and it is only ever replaced
        g.q_end = [float(x) for x in self.js[1]]  # where the arm was (not reached: where to rerun it from)
        self.runs.append(g)
        self.current = None
        return True

    # ------------------------------------------------------------ the figures
    def controller_diags(self) -> list[tuple[float, dict[str, str]]]:
        """The controller's statuses in the measured window (so far)."""
        return self.diags["controller"][self._n_diag0.get("controller", 0):]

    def periods(self, wall: float) -> dict[str, Any]:
        """The command periods of the window ``wall`` [s] long: overall, by callback, after the relay
        (None without) and per :data:`WINDOW_S` window (with the controller's worst step p95 in it)."""
        arr = np.array(self.arrivals["controller"][self._i0["controller"]:])
        c_diag = self.controller_diags()
        windows = []
        for w0 in np.arange(0.0, wall, WINDOW_S):
            sel = arr[(arr >= self.t0 + w0) & (arr < self.t0 + w0 + WINDOW_S)]
            if sel.size > 2:
                ws_ = period_stats(sel)
                steps_w = [float(d.get("step_ms_p95", "nan")) for t, d in c_diag
                           if self.t0 + w0 <= t < self.t0 + w0 + WINDOW_S]
                windows.append({"from_s": float(w0), "p95_ms": ws_["p95_ms"], "max_ms": ws_["max_ms"],
                                "share_over_limit": ws_["share_over_limit"],
                                "controller_step_ms_p95": max(steps_w, default=math.nan)})
        relayed = period_stats(np.array(self.arrivals["bridge"][self._i0["bridge"]:])) if self.relay else None
        by_callback = period_stats(np.array(self.callback_t[self._ic0:]))
        return {"periods": period_stats(arr), "periods_by_callback": by_callback, "periods_after_relay": relayed,
                "windows_10s": windows}

    def counters(self, who: str, keys: Sequence[str]) -> dict[str, int]:
        """The increase of ``who``'s counters ``keys`` over the window (from its last status before it)."""
        seen = self.diags[who]
        if not seen:
            return {}
        n0 = self._n_diag0.get(who, 0)
        first = seen[max(n0 - 1, 0)][1] if n0 else {}
        last = seen[-1][1]
        return {k: int(last.get(k, "0")) - int(first.get(k, "0")) for k in keys}

    def bridge_figures(self) -> dict[str, Any]:
        last = self.diags["sim_bridge"][-1][1] if self.diags["sim_bridge"] else {}
        return self.counters("sim_bridge", ("received", "rejected", "replaced", "timeouts")) | {
            "lag_ms": float(last.get("lag_ms", "nan")), "last_rejection": last.get("last_rejection", ""),
            # the least slack of a stamped trajectory at the bridge's receipt, since the bridge started
            "min_time_left_ms": _number(last.get("min_time_left_ms", "nan"))}

    def relay_figures(self, cfg: BenchConfig) -> dict[str, Any]:
        if not cfg.relay:
            return {}
        last = self.diags["command_relay"][-1][1] if self.diags["command_relay"] else {}
        return self.counters("command_relay", ("received", "forwarded", "dropped", "reordered")) | {
            "send_late_ms_p95": float(last.get("send_late_ms_p95", "nan")),
            "send_late_ms_max": float(last.get("send_late_ms_max", "nan")),
            "max_delay_ms": cfg.relay_delay * 1e3, "drop_every": cfg.relay_drop}


def _number(text: str) -> float:
    """A diagnostics value as a float; NaN for one that is not a number (e.g. 'none')."""
    try:
        return float(text)
    except ValueError:
        return math.nan
