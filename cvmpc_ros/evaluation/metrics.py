"""The paper's metrics (Sec. V): success, and over successful episodes mean +- standard error of
the maximum tilt angle, linear and angular tray speed."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

GOAL_TOLERANCE = 0.02  #: [m] tray within this of the goal
REST_TOLERANCE = 0.02  #: [-] ||[v; w]|| below this (m/s and rad/s combined)
SLIP_LIMIT = 0.02  #: [m] object displacement on the tray that fails an episode


@dataclass
class Settling:
    """The at-rest streak that makes a goal reached: the tray within ``goal_tolerance`` of the goal
    and ||[v; w]|| below ``rest_tolerance`` for ``settle_steps`` consecutive control periods."""

    settle_steps: int = 5
    goal_tolerance: float = GOAL_TOLERANCE  #: [m]
    rest_tolerance: float = REST_TOLERANCE  #: [-]
    at_rest: int = 0  #: periods of the current streak
    reached_at: float | None = None  #: time of the streak's first period (None: no streak)

    def update(self, dist: float, speed: float, t: float) -> bool:
        """One period at time ``t`` with the tray ``dist`` [m] from the goal at ``speed``; whether
        the streak is now long enough."""
        if dist < self.goal_tolerance and speed < self.rest_tolerance:
            self.at_rest += 1
            if self.reached_at is None:
                self.reached_at = t
            return self.at_rest >= self.settle_steps
        self.at_rest, self.reached_at = 0, None
        return False


@dataclass
class EpisodeResult:
    goal: list[float]  #: [m]
    success: bool  #: reached and slip < SLIP_LIMIT, not tipped or fallen
    reached: bool  #: tray reached the goal at rest within the time limit
    slip_m: float  #: [m] the largest slip of the episode
    time_s: float  #: [s] time to reach the goal (the time limit if not reached)
    alpha_max_deg: float  #: [deg] max tray tilt
    v_max: float  #: [m/s] max ||v|| of the tray
    omega_max: float  #: [rad/s] max ||w|| of the tray
    failure: str = ""  #: '', 'slip', 'tipped', 'fallen', 'timeout'
    step_ms: float = 0.0  #: [ms] median MPC step
    trace: dict[str, list[float]] = field(default_factory=dict)  #: time series (for plots)

    def to_json(self) -> dict[str, object]:
        return {
            "goal": self.goal, "success": self.success, "reached": self.reached, "slip_m": self.slip_m,
            "time_s": self.time_s, "alpha_max_deg": self.alpha_max_deg, "v_max": self.v_max,
            "omega_max": self.omega_max, "failure": self.failure, "step_ms": self.step_ms,
        }


def mean_sem(values: Sequence[float]) -> dict[str, float]:
    """Mean and standard error of the mean (nan when empty; sem 0 for a single value)."""
    x = np.asarray(list(values), dtype=np.float64)
    if x.size == 0:
        return {"mean": math.nan, "sem": math.nan}
    sem = float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else 0.0
    return {"mean": float(x.mean()), "sem": sem}


def summarize(episodes: Sequence[EpisodeResult]) -> dict[str, object]:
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
    }
