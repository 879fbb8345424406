"""Demonstrations on the real robot: the tray from the measured joints, the home position (no ROS).

Without a simulator there is no ground-truth tray pose: :class:`TrayJudge` computes the tray's
position and speed ||[v; w]|| = ||J(q) dq|| from each measured joint state by forward kinematics
(Pinocchio on the robot profile, the model every other component uses), at most once per
``period`` of stamp time (a real arm publishes its joint states at 1 kHz; the judgement needs the
control rate). :func:`home_position` is where the demonstrator homes the tray before each episode:
the tray of the profile's start configuration, or a given position.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from cvmpc_ros.errors import ConfigError, InputError


class TrayJudge:
    """Tray position [m] and speed ||[v; w]|| from joint states, decimated to ``period`` [s].

    Args:
        model: a :class:`~cvmpc_ros.robot.model.RobotModel` (its ``tray_state``).
        period: [s] the least stamp time between two judged states (0: every state).
    """

    def __init__(self, model: Any, period: float = 0.02) -> None:
        if not (math.isfinite(period) and period >= 0.0):
            raise ConfigError(f"judge_period must be >= 0 s, got {period}", field="judge_period")
        self.model = model
        self.period = float(period)
        self.nq = int(model.nq)
        self.t_last: float | None = None
        self._zero = np.zeros(self.nq)

    def tray(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, float]:
        """(p (3,) [m] world, ||[v; w]||) of one joint state."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        dq = np.ascontiguousarray(dq, dtype=np.float64)
        if q.shape != (self.nq,) or dq.shape != (self.nq,):
            raise InputError(f"joint state must have {self.nq} positions and velocities, got {q.shape}, {dq.shape}")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            raise InputError("joint state contains NaN or inf")
        st = self.model.tray_state(q, dq, self._zero)
        return st["p"], math.hypot(float(np.linalg.norm(st["v"])), float(np.linalg.norm(st["w"])))

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, float] | None:
        """The tray of a joint state stamped ``t`` [s], or None when within ``period`` of the last
        judged one (or older). A stamp that jumps back (a restarted robot) starts over."""
        if self.t_last is not None and self.t_last - 1.0 < t < self.t_last + self.period - 1e-9:
            return None
        out = self.tray(q, dq)
        self.t_last = float(t)
        return out


def home_position(model: Any, start: str, position: Sequence[float] = ()) -> np.ndarray:
    """(3,) [m] world: the tray of the profile's start configuration ``start``, or ``position``.

    Raises:
        ConfigError: an unknown start, or a ``position`` that is not 3 finite numbers.
    """
    if len(position):
        p = np.asarray(position, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ConfigError(f"home_position must be 3 finite numbers [m] (or empty), got {list(position)}",
                              field="home_position")
        return p
    q = model.config.home_q(start)
    return np.asarray(model.tray_state(q, np.zeros_like(q), np.zeros_like(q))["p"], dtype=np.float64)
