"""cvmpc eval's reference time and summary: the friction-limited minimum time against an integrated
bang-bang profile, the episode JSON with it, the medians / tails of ``summarize``, the printed
episode line; and two lockstep episodes with the same seed give identical results."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from cvmpc_ros.evaluation.metrics import EpisodeResult, min_time_rest_to_rest, summarize


def _integrate_rest_to_rest(d: float, a: float, v_max: float | None, dt: float) -> tuple[float, float, float]:
    """An independent reference: a double integrator driven from rest by the time-optimal rule
    (brake at -a once the remaining distance is within the braking distance, else accelerate at
    +a up to v_max, else coast), stepped with ``dt`` [s] (exact per step: constant acceleration)
    until it stops. Returns (time, distance covered, peak speed)."""
    x = v = t = v_peak = 0.0
    while True:
        if v > 0.0 and d - x <= v * v / (2.0 * a) + 1e-15:
            acc = -a
        elif v_max is not None and v >= v_max:
            acc = 0.0
        else:
            acc = a
        h = dt
        if acc < 0.0 and v + acc * h <= 0.0:  # stops within this step
            h = v / a
        elif acc > 0.0 and v_max is not None and v + acc * h > v_max:
            h = (v_max - v) / a  # reaches the limit within this step
        x += v * h + 0.5 * acc * h * h
        v = max(0.0, v + acc * h)
        t += h
        v_peak = max(v_peak, v)
        if v == 0.0 and acc < 0.0:
            return t, x, v_peak


@pytest.mark.parametrize("d, a", [(0.3, 0.3 * 9.81), (0.55, 2.0), (0.05, 0.5 * 9.81)])
def test_min_time_is_the_integrated_bang_bang(d: float, a: float) -> None:
    t_ref, x_ref, v_peak = _integrate_rest_to_rest(d, a, None, dt=1e-5)
    assert x_ref == pytest.approx(d, abs=5e-5)  # the reference itself ends at rest at the goal
    assert v_peak == pytest.approx(math.sqrt(d * a), rel=1e-4)
    assert min_time_rest_to_rest(d, a) == pytest.approx(t_ref, abs=5e-5)
    # a speed limit above the bang-bang's peak changes nothing
    assert min_time_rest_to_rest(d, a, v_max=1.01 * v_peak) == pytest.approx(t_ref, abs=5e-5)


@pytest.mark.parametrize("d, a, v", [(0.6, 0.3 * 9.81, 1.2), (1.0, 1.0, 0.5), (0.3, 2.0, 0.6)])
def test_min_time_with_a_speed_limit_is_the_integrated_bang_coast_bang(d: float, a: float, v: float) -> None:
    assert d > v * v / a, "the cases must be limited by the speed"
    t_ref, x_ref, v_peak = _integrate_rest_to_rest(d, a, v, dt=1e-5)
    assert x_ref == pytest.approx(d, abs=5e-5) and v_peak == pytest.approx(v, abs=1e-12)
    t = min_time_rest_to_rest(d, a, v_max=v)
    assert t == pytest.approx(t_ref, abs=5e-5)
    assert t > min_time_rest_to_rest(d, a)


def test_min_time_closed_form_values_and_errors() -> None:
    assert min_time_rest_to_rest(0.5, 2.0) == pytest.approx(1.0, abs=1e-15)  # 2 sqrt(0.5 / 2)
    assert min_time_rest_to_rest(1.0, 1.0, v_max=0.5) == pytest.approx(2.5, abs=1e-15)  # 1/0.5 + 0.5/1
    assert min_time_rest_to_rest(0.0, 1.0) == 0.0
    for bad in ((-0.1, 1.0, None), (0.1, 0.0, None), (0.1, 1.0, 0.0), (math.nan, 1.0, None)):
        with pytest.raises(ValueError):
            min_time_rest_to_rest(*bad)


def _ep(time_s: float, t_min: float, v_max: float, *, success: bool = True, reached: bool = True,
        failure: str = "") -> EpisodeResult:
    return EpisodeResult(goal=[0.4, 0.1, 0.5], success=success, reached=reached, slip_m=0.001, time_s=time_s,
                         alpha_max_deg=5.0, v_max=v_max, omega_max=0.5, failure=failure, step_ms=3.0,
                         t_min_s=t_min, t_min_vlim_s=t_min + 0.01)


def test_episode_json_has_the_reference_and_round_trips() -> None:
    e = _ep(2.0, 0.8, 0.6)
    d = json.loads(json.dumps(e.to_json()))
    assert d["t_min_s"] == 0.8 and d["t_min_vlim_s"] == pytest.approx(0.81) and d["time_ratio"] == 2.5
    back = EpisodeResult.from_json(d)
    assert back == e and back.to_json() == e.to_json()
    # not reached: no ratio (nan in the JSON), and it still round-trips
    f = _ep(8.0, 0.8, 0.3, success=False, reached=False, failure="timeout")
    text = json.dumps(f.to_json())
    g = json.loads(text)
    assert math.isnan(g["time_ratio"]) and g["failure"] == "timeout"
    assert EpisodeResult.from_json(g) == f
    # a JSON of before the reference: nan, no ratio
    old = {k: v for k, v in e.to_json().items() if k not in ("t_min_s", "t_min_vlim_s", "time_ratio")}
    o = EpisodeResult.from_json(old)
    assert math.isnan(o.t_min_s) and math.isnan(o.time_ratio)


def test_summarize_medians_and_tails_by_hand() -> None:
    ok = [_ep(1.0, 0.5, 0.3), _ep(2.0, 1.0, 0.5), _ep(3.0, 1.0, 0.4), _ep(4.0, 2.0, 0.6), _ep(10.0, 2.0, 0.2)]
    bad = [_ep(8.0, 0.7, 2.0, success=False, reached=False, failure="timeout"),
           _ep(0.5, 0.1, 3.0, success=False, reached=True, failure="slip")]  # not successful: not counted
    s = summarize(ok + bad)
    assert s["n_episodes"] == 7 and s["success_rate"] == pytest.approx(5 / 7)
    assert s["failures"] == {"timeout": 1, "slip": 1}
    m = s["metrics"]
    assert isinstance(m, dict) and m["time_s"]["mean"] == pytest.approx(4.0)  # the existing keys stay
    q = s["distribution"]
    assert isinstance(q, dict)
    # times 1 2 3 4 10: median 3; p95 at rank 0.95 * 4 = 3.8 between 4 and 10: 4 + 0.8 * 6
    assert q["time_s_median"] == pytest.approx(3.0) and q["time_s_p95"] == pytest.approx(8.8)
    # ratios 2 2 3 2 5 -> 2 2 2 3 5: median 2; p95 3 + 0.8 * 2
    assert q["time_ratio_median"] == pytest.approx(2.0) and q["time_ratio_p95"] == pytest.approx(4.6)
    assert q["v_max_median"] == pytest.approx(0.4) and q["v_max_max"] == pytest.approx(0.6)
    # the minimum time over all episodes: 0.1 0.5 0.7 1 1 2 2 -> 1
    assert q["t_min_s_median"] == pytest.approx(1.0)
    empty = summarize([bad[0]])["distribution"]
    assert isinstance(empty, dict) and math.isnan(empty["time_s_median"]) and math.isnan(empty["v_max_max"])


def test_eval_episode_line() -> None:
    from cvmpc_ros.cli.eval import episode_line

    line = episode_line(3, _ep(2.0, 0.8, 0.61))
    assert line == ("episode   3: ok      time 2.00 s, t_min 0.80 s, ratio 2.50, tilt 5.0 deg, |v|max 0.61 m/s, "
                    "slip 1.0 mm")
    miss = episode_line(4, _ep(8.0, 0.8, 0.3, success=False, reached=False, failure="timeout"))
    assert "timeout" in miss and "ratio -" in miss and "limit 8 s" in miss


def test_min_times_use_the_simulated_object_and_the_speed_limit() -> None:
    """The reference takes the simulator's object (its true mu), not what the controller believes."""
    from cvmpc_ros.evaluation.episode import min_times

    sim = SimpleNamespace(object=SimpleNamespace(mu=0.3), physics=SimpleNamespace(gravity=9.81))
    ctl = SimpleNamespace(spec=SimpleNamespace(tray_velocity=SimpleNamespace(linear_limit=1.2)))
    p0, goal = np.array([0.4, 0.0, 0.5]), np.array([0.4, 0.6, 0.5])
    t, t_v = min_times(ctl, sim, p0, goal)  # type: ignore[arg-type]
    assert t == pytest.approx(2.0 * math.sqrt(0.6 / (0.3 * 9.81)))
    assert t_v == pytest.approx(0.6 / 1.2 + 1.2 / (0.3 * 9.81))  # 0.6 m > 1.2^2 / (mu g) = 0.49 m
    no_limit = SimpleNamespace(spec=SimpleNamespace(tray_velocity=None))
    assert min_times(no_limit, sim, p0, goal) == (t, t)  # type: ignore[arg-type]


def test_lockstep_episodes_with_one_seed_are_identical() -> None:
    """Two short episodes with the same seed: bit-identical traces and results (the optimizer's
    noise is reseeded, nothing depends on wall time); the reference is the true object's."""
    pytest.importorskip("mujoco")
    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.evaluation.episode import run_episode
    from cvmpc_ros.objects import load_object
    from sim_bridge.simulator import Simulator

    obj = load_object("cube")
    ctl = make_controller("mpc-friction", obj, mu=0.5)  # a biased belief: the reference keeps the true mu
    sim = Simulator(obj, tracking="computed_torque")
    goal = np.array([0.45, 0.25, 0.5])
    runs = [run_episode(ctl, sim, obj, goal, seed=7, time_limit=0.6, keep_trace=True) for _ in range(2)]
    a, b = (r.to_json() for r in runs)
    a.pop("step_ms")
    b.pop("step_ms")
    assert json.dumps(a) == json.dumps(b)
    assert runs[0].trace == runs[1].trace and len(runs[0].trace["t"]) == 30
    p0 = sim.reset(object=obj, start="center").tray_pos
    assert runs[0].t_min_s == pytest.approx(2.0 * math.sqrt(float(np.linalg.norm(goal - p0)) / (0.3 * 9.81)),
                                            rel=1e-12)
    third = run_episode(ctl, sim, obj, goal, seed=8, time_limit=0.6, keep_trace=True)
    assert third.trace["speed"] != runs[0].trace["speed"], "another seed must change the noise (the test can fail)"
