"""The safety filter: limits on every command, never a non-finite value out."""

from __future__ import annotations

import numpy as np
import pytest

from cvmpc_ros.control.safety import SafetyConfig, SafetyFilter
from cvmpc_ros.errors import InputError


@pytest.fixture
def filt(panda):  # type: ignore[no-untyped-def]
    return SafetyFilter(SafetyConfig(), panda.config.limits, panda.q_lower, panda.q_upper)


def test_limits_hold_on_random_requests(panda, filt, rng) -> None:  # type: ignore[no-untyped-def]
    cfg = filt.cfg
    q = panda.config.home_q("center")
    dq = np.zeros(7)
    prev = np.zeros(7)
    worst = {"acc": 0.0, "vel": 0.0, "jerk": 0.0, "pos": 0.0}
    for _ in range(2000):
        req = rng.normal(0.0, 40.0, 7)  # far beyond the limits
        c = filt(q, dq, req)
        assert np.all(np.isfinite(c.q)) and np.all(np.isfinite(c.dq)) and np.all(np.isfinite(c.ddq))
        worst["acc"] = max(worst["acc"], float(np.max(np.abs(c.ddq) - filt.a_max)))
        worst["vel"] = max(worst["vel"], float(np.max(np.abs(c.dq) - filt.v_max)))
        worst["jerk"] = max(worst["jerk"], float(np.max(np.abs(c.ddq - prev) - filt.j_max * cfg.dt)))
        worst["pos"] = max(worst["pos"], float(np.max(np.maximum(c.q - filt.hi, filt.lo - c.q))))
        # the next knot of a constant-jerk ramp from the previous acceleration
        assert np.allclose(c.dq, dq + 0.5 * cfg.dt * (prev + c.ddq))
        assert np.allclose(c.q, q + cfg.dt * dq + cfg.dt ** 2 * (2.0 * prev + c.ddq) / 6.0)
        q, dq, prev = c.q, c.dq, c.ddq
    assert all(v <= 1e-9 for v in worst.values()), f"limit exceeded by {worst}"


def test_non_finite_request_brakes_and_non_finite_state_holds(panda, filt) -> None:  # type: ignore[no-untyped-def]
    q = panda.config.home_q("center")
    dq = np.full(7, 0.5)
    c = filt(q, dq, np.array([np.nan, 0, 0, 0, np.inf, 0, 0]))
    assert c.rejected and "non-finite" in c.reason and np.all(np.isfinite(c.ddq))
    assert np.all(np.abs(c.dq) < np.abs(dq)), f"did not brake: {c.dq}"
    held = filt(np.full(7, np.nan), dq, np.zeros(7))
    assert held.rejected and np.array_equal(held.q, c.q) and not np.any(held.dq)
    fresh = SafetyFilter(SafetyConfig(), panda.config.limits, panda.q_lower, panda.q_upper)
    with pytest.raises(InputError, match="non-finite state"):
        fresh(np.full(7, np.nan), dq, np.zeros(7))


def test_brakes_before_position_limit(panda, filt) -> None:  # type: ignore[no-untyped-def]
    q = panda.config.home_q("center")
    dq = np.zeros(7)
    for _ in range(400):  # push joint 1 up at full acceleration
        c = filt(q, dq, np.array([100.0, 0, 0, 0, 0, 0, 0]))
        q, dq = c.q, c.dq
    assert q[0] <= filt.hi[0] + 1e-12 and abs(dq[0]) < 1e-6, f"q1 {q[0]} (limit {filt.hi[0]}), dq1 {dq[0]}"
