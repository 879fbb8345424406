"""The paper's metrics (Sec. V): success, and over successful episodes mean +- standard error of
the maximum tilt angle, linear and angular tray speed; beside them the time to goal against the
friction-limited minimum time of the goal (:func:`min_time_rest_to_rest`).

The episode judge lives here and only here: the thresholds (:data:`GOAL_TOLERANCE`,
:data:`REST_TOLERANCE`, :data:`SLIP_LIMIT`), the at-goal-and-at-rest test of one period
(:func:`at_goal_at_rest`), the failure and its precedence (:func:`failure_of`: fallen, tipped,
slip over the limit), success (:func:`succeeded`) and the at-rest streak over time
(:class:`Settling`, whose :meth:`Settling.judge` puts them together for one period). Every place
that decides reached / slip / success uses them (``test/test_episode_judge.py`` lists them):
``cvmpc eval`` and the goal sequences (:class:`~cvmpc_ros.evaluation.episode.GoalJudge`, fed the
simulated tray), the real-time bench's goal watch, the demonstrator's monitor
(:class:`~cvmpc_ros.demos.monitor.EpisodeMonitor`, fed ground-truth or measured tray states), the
summary of a recorded bag (``cvmpc demo``), the labeling's ground-truth slip, and the control
loop's ``reached`` status (fed the *commanded* tray state, one period, no streak).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

GOAL_TOLERANCE = 0.02  #: [m] tray within this of the goal
REST_TOLERANCE = 0.02  #: [-] ||[v; w]|| below this (m/s and rad/s combined)
SLIP_LIMIT = 0.02  #: [m] object displacement on the tray that fails an episode

#: :func:`failure_of`'s failures, in their precedence
FALLEN, TIPPED, SLIP = "fallen", "tipped", "slip"
REACHED = "reached"  #: :meth:`Settling.judge`: the at-rest streak is complete


def at_goal_at_rest(dist: float, speed: float, goal_tolerance: float = GOAL_TOLERANCE,
                    rest_tolerance: float = REST_TOLERANCE) -> bool:
    """One period's test of the paper's success criterion: the tray ``dist`` [m] from the goal,
    strictly within ``goal_tolerance``, and at rest, its ``speed`` ||[v; w]|| (m/s and rad/s
    combined) strictly below ``rest_tolerance``. Exactly at a tolerance is outside; nan is outside.

    Which tray state it is fed is the caller's: the simulated one (evaluation, demonstrator in
    simulation), the measured one (forward kinematics of the joint states: the real arm), or the
    commanded one (the control loop's ``reached`` status)."""
    return dist < goal_tolerance and speed < rest_tolerance


def failure_of(slip: float, *, tipped: bool = False, fallen: bool = False, slip_limit: float = SLIP_LIMIT) -> str:
    """The failure of a period: ``'fallen'``, else ``'tipped'``, else ``'slip'`` when ``slip`` [m]
    (the object's displacement on the tray) exceeds ``slip_limit`` (a slip exactly at the limit, or
    nan, does not fail); ``''`` when none."""
    if fallen:
        return FALLEN
    if tipped:
        return TIPPED
    return SLIP if slip > slip_limit else ""


def succeeded(reached: bool, slip_max: float, slip_limit: float = SLIP_LIMIT) -> bool:
    """Success of a judged goal: reached, and the largest slip strictly below ``slip_limit``. (A goal
    reached with a slip exactly at the limit did not fail (:func:`failure_of`) but is no success.)"""
    return reached and slip_max < slip_limit


def min_time_rest_to_rest(distance: float, a_max: float, v_max: float | None = None) -> float:
    """[s] The minimum time to move ``distance`` [m] along a straight line from rest to rest with
    the acceleration bounded by ``a_max`` [m/s^2] (and the speed by ``v_max`` [m/s], if given).

    The optimum is bang-bang: full acceleration to the midpoint, full deceleration after it,
    ``t = 2 sqrt(d / a_max)`` (peak speed ``sqrt(d a_max)``). With a speed limit below that peak
    (``d > v_max^2 / a_max``) it is bang-coast-bang: accelerate to ``v_max``, coast, brake,
    ``t = d / v_max + v_max / a_max``.

    As the reference of an episode, ``a_max = mu g`` with the object's true friction coefficient:
    a level tray holds the object while the horizontal acceleration stays within ``mu g``, so no
    controller moves the object over that distance faster without it slipping. It is a bound of
    the horizontal motion; a goal with a height change is treated as the same straight line
    (the vertical acceleration, which changes the normal force, is ignored), and the arm's own
    limits (joint speeds, jerk) are not part of it.

    Raises:
        ValueError: a negative distance, a non-positive ``a_max`` or ``v_max``.
    """
    d, a = float(distance), float(a_max)
    if not d >= 0.0:
        raise ValueError(f"distance must be >= 0, got {distance}")
    if not a > 0.0:
        raise ValueError(f"a_max must be > 0, got {a_max}")
    if v_max is not None and not float(v_max) > 0.0:
        raise ValueError(f"v_max must be > 0, got {v_max}")
    if v_max is None or d <= float(v_max) ** 2 / a:
        return 2.0 * math.sqrt(d / a)
    v = float(v_max)
    return d / v + v / a


@dataclass
class Settling:
    """The at-rest streak that makes a goal reached: :func:`at_goal_at_rest` (the tray within
    ``goal_tolerance`` of the goal and ||[v; w]|| below ``rest_tolerance``) for ``settle_steps``
    consecutive periods; the goal's time is that of the streak's first period. A period outside
    breaks the streak; the next one inside starts a new one (and a new time).

    :meth:`update` is the streak alone; :meth:`judge` is one whole period of the episode judge:
    the failure first (:func:`failure_of`), then the streak. The caller says what a period is and
    what it feeds: control periods of the simulated tray (``cvmpc eval``), consecutive tray poses
    (the demonstrator, a bag's summary), measured joint states (a real-time run)."""

    settle_steps: int = 5
    goal_tolerance: float = GOAL_TOLERANCE  #: [m]
    rest_tolerance: float = REST_TOLERANCE  #: [-]
    at_rest: int = 0  #: periods of the current streak
    reached_at: float | None = None  #: time of the streak's first period (None: no streak)

    def update(self, dist: float, speed: float, t: float) -> bool:
        """One period at time ``t`` with the tray ``dist`` [m] from the goal at ``speed``; whether
        the streak is now long enough."""
        if at_goal_at_rest(dist, speed, self.goal_tolerance, self.rest_tolerance):
            self.at_rest += 1
            if self.reached_at is None:
                self.reached_at = t
            return self.at_rest >= self.settle_steps
        self.at_rest, self.reached_at = 0, None
        return False

    def judge(self, dist: float, speed: float, t: float, slip: float, *, tipped: bool = False,
              fallen: bool = False, slip_limit: float = SLIP_LIMIT) -> str:
        """One period: its failure (:func:`failure_of`; the streak is then left as it was), else
        :data:`REACHED` when :meth:`update` completes the streak, else ``''`` (going on)."""
        why = failure_of(slip, tipped=tipped, fallen=fallen, slip_limit=slip_limit)
        if why:
            return why
        return REACHED if self.update(dist, speed, t) else ""


@dataclass
class EpisodeResult:
    goal: list[float]  #: [m]
    success: bool  #: :func:`succeeded`: reached (so not tipped or fallen) and slip < SLIP_LIMIT
    reached: bool  #: tray reached the goal at rest within the time limit
    slip_m: float  #: [m] the largest slip of the episode
    time_s: float  #: [s] time to reach the goal (the time limit if not reached)
    alpha_max_deg: float  #: [deg] max tray tilt
    v_max: float  #: [m/s] max ||v|| of the tray
    omega_max: float  #: [rad/s] max ||w|| of the tray
    failure: str = ""  #: '', 'slip', 'tipped', 'fallen', 'timeout'
    step_ms: float = 0.0  #: [ms] median MPC step
    trace: dict[str, list[float]] = field(default_factory=dict)  #: time series (for plots)
    #: [s] friction-limited minimum time of the goal: :func:`min_time_rest_to_rest` of the straight
    #: line from the tray's position at the goal's start, ``a_max`` = the true object's mu * g
    t_min_s: float = math.nan
    #: [s] the same with the controller's tray speed limit (``tray_velocity.linear_limit``; no
    #: limit: = ``t_min_s``)
    t_min_vlim_s: float = math.nan

    @property
    def time_ratio(self) -> float:
        """[-] ``time_s / t_min_s`` for a reached goal (nan otherwise, or without ``t_min_s``)."""
        if not self.reached or not self.t_min_s > 0.0:
            return math.nan
        return self.time_s / self.t_min_s

    def to_json(self) -> dict[str, object]:
        return {
            "goal": self.goal, "success": self.success, "reached": self.reached, "slip_m": self.slip_m,
            "time_s": self.time_s, "alpha_max_deg": self.alpha_max_deg, "v_max": self.v_max,
            "omega_max": self.omega_max, "failure": self.failure, "step_ms": self.step_ms,
            "t_min_s": self.t_min_s, "t_min_vlim_s": self.t_min_vlim_s, "time_ratio": self.time_ratio,
        }

    @classmethod
    def from_json(cls, d: dict[str, object]) -> EpisodeResult:
        """The inverse of :meth:`to_json` (no trace; ``time_ratio`` is derived; JSONs written
        before ``t_min_s`` existed give nan)."""
        def num(key: str, default: float = math.nan) -> float:
            v = d.get(key, default)
            return float(v) if isinstance(v, (int, float)) else default

        goal = d["goal"]
        assert isinstance(goal, list)
        return cls(goal=[float(x) for x in goal], success=bool(d["success"]), reached=bool(d["reached"]),
                   slip_m=num("slip_m"), time_s=num("time_s"), alpha_max_deg=num("alpha_max_deg"),
                   v_max=num("v_max"), omega_max=num("omega_max"), failure=str(d.get("failure", "")),
                   step_ms=num("step_ms", 0.0), t_min_s=num("t_min_s"), t_min_vlim_s=num("t_min_vlim_s"))


def mean_sem(values: Sequence[float]) -> dict[str, float]:
    """Mean and standard error of the mean (nan when empty; sem 0 for a single value)."""
    x = np.asarray(list(values), dtype=np.float64)
    if x.size == 0:
        return {"mean": math.nan, "sem": math.nan}
    sem = float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else 0.0
    return {"mean": float(x.mean()), "sem": sem}


def _quantile(values: Sequence[float], q: float) -> float:
    """The ``q``-quantile (0..1) of the finite values, numpy's linear interpolation; nan when none."""
    x = np.asarray(list(values), dtype=np.float64)
    x = x[np.isfinite(x)]
    return float(np.quantile(x, q)) if x.size else math.nan


def distribution(episodes: Sequence[EpisodeResult]) -> dict[str, float]:
    """Medians and tails beside the means: over the successful episodes the median and 95th
    percentile of the time to goal [s] and of the time ratio (time / friction-limited minimum
    time), the median and the maximum of the peak tray speed [m/s]; over all episodes the median
    minimum time [s]. Percentiles interpolate linearly (numpy's default); nan when empty."""
    ok = [e for e in episodes if e.success]
    return {
        "time_s_median": _quantile([e.time_s for e in ok], 0.5),
        "time_s_p95": _quantile([e.time_s for e in ok], 0.95),
        "time_ratio_median": _quantile([e.time_ratio for e in ok], 0.5),
        "time_ratio_p95": _quantile([e.time_ratio for e in ok], 0.95),
        "v_max_median": _quantile([e.v_max for e in ok], 0.5),
        "v_max_max": _quantile([e.v_max for e in ok], 1.0),
        "t_min_s_median": _quantile([e.t_min_s for e in episodes], 0.5),
    }


def summarize(episodes: Sequence[EpisodeResult]) -> dict[str, object]:
    """The summary of ``cvmpc eval``: counts, failures, ``metrics`` (mean +- sem, the paper's) and
    ``distribution`` (:func:`distribution`)."""
    ok = [e for e in episodes if e.success]
    fails: dict[str, int] = {}
    for e in episodes:
        if not e.success:
            fails[e.failure or "unknown"] = fails.get(e.failure or "unknown", 0) + 1
    return {
        "n_episodes": len(episodes),
        "success_rate": len(ok) / len(episodes) if episodes else math.nan,
        "failures": fails,
        "metrics": {
            "alpha_max_deg": mean_sem([e.alpha_max_deg for e in ok]),
            "v_max": mean_sem([e.v_max for e in ok]),
            "omega_max": mean_sem([e.omega_max for e in ok]),
            "step_ms": mean_sem([e.step_ms for e in episodes]),
            "time_s": mean_sem([e.time_s for e in ok]),
            "slip_m": mean_sem([e.slip_m for e in episodes]),
        },
        "distribution": distribution(episodes),
    }
