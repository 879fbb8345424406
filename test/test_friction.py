"""Friction and tipping physics of the tray-object contact against the analytic conditions.

All use the ``slide`` variant of the scene (same builder, same contact parameters): the tray on
x/y/z slide joints, heavy and gravity-compensated, so a force ``SLIDE_TRAY_MASS * a`` accelerates
it at exactly ``a`` (relative error m_object / SLIDE_TRAY_MASS ~ 1e-4). A static incline is made by
tilting gravity. Displacements are measured in the tray frame (the slip definition).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from cvmpc_ros.objects import ObjectSpec, load_object
from sim_bridge.scene import SLIDE_TRAY_MASS, Scene, build_scene, object_pose_in_tray

G = 9.81  # [m/s^2] the scene's gravity (config/sim.yaml physics.gravity)


def _start(obj: ObjectSpec) -> tuple[Scene, mujoco.MjModel, mujoco.MjData]:
    sc = build_scene(obj, mount="slide")
    m = sc.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, sc.home_key)
    return sc, m, d


def _displacement(sc: Scene, m: mujoco.MjModel, d: mujoco.MjData, p0: np.ndarray) -> float:
    p, _ = object_pose_in_tray(m, d, sc)
    return float(np.linalg.norm(p - p0))


def incline(mu: float, tan_ratio: float, seconds: float, stop_at: float = math.inf) -> tuple[float, float]:
    """Cube on a static tray tilted by theta with tan(theta) = tan_ratio * mu.

    Returns (displacement [m] after ``seconds`` or once it exceeds ``stop_at``, time [s]).
    """
    sc, m, d = _start(load_object("cube").with_properties(mu=mu))
    th = math.atan(tan_ratio * mu)
    m.opt.gravity[:] = [G * math.sin(th), 0.0, -G * math.cos(th)]
    mujoco.mj_forward(m, d)
    p0, _ = object_pose_in_tray(m, d, sc)
    dist = 0.0
    for _ in range(round(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
        dist = _displacement(sc, m, d, p0)
        if dist > stop_at:
            break
    return dist, float(d.time)


def lateral(obj: ObjectSpec, accel: float, seconds: float) -> tuple[float, float]:
    """Tray accelerating along +x at ``accel`` [m/s^2] for ``seconds``.

    Returns (max object displacement in the tray frame [m], max tilt [deg]).
    """
    sc, m, d = _start(obj)
    mujoco.mj_forward(m, d)
    p0, _ = object_pose_in_tray(m, d, sc)
    worst, tilt = 0.0, 0.0
    x = int(sc.robot_dof[0])
    for _ in range(round(seconds / m.opt.timestep)):
        d.qfrc_applied[x] = SLIDE_TRAY_MASS * accel
        mujoco.mj_step(m, d)
        p, q = object_pose_in_tray(m, d, sc)
        worst = max(worst, float(np.linalg.norm(p - p0)))
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, q)
        tilt = max(tilt, math.degrees(math.acos(max(-1.0, min(1.0, r[8])))))
    return worst, tilt


@pytest.mark.parametrize("mu", [0.2, 0.3, 0.5])
def test_incline_sticks_below_and_slides_above_friction_angle(mu: float) -> None:
    stay, _ = incline(mu, 0.8, 2.0)
    assert stay < 1e-3, f"mu {mu}: tan(theta) = 0.8 mu, object crept {stay * 1e3:.4f} mm in 2 s (limit 1 mm)"
    slide, t = incline(mu, 1.2, 2.0, stop_at=0.02)
    assert slide > 0.02, f"mu {mu}: tan(theta) = 1.2 mu, object slid only {slide * 1e3:.2f} mm in {t} s (> 20)"


@pytest.mark.parametrize("mu", [0.2, 0.3, 0.5])
def test_incline_sliding_acceleration_is_coulomb(mu: float) -> None:
    t = 0.3
    got, _ = incline(mu, 1.2, t)
    th = math.atan(1.2 * mu)
    want = 0.5 * G * (math.sin(th) - mu * math.cos(th)) * t * t
    assert abs(got - want) < 0.05 * want, (
        f"mu {mu}: slid {got * 1e3:.3f} mm in {t} s, Coulomb friction predicts {want * 1e3:.3f} mm (5 %)"
    )


@pytest.mark.parametrize("mu", [0.2, 0.3, 0.5])
def test_lateral_acceleration_sticks_below_and_slips_above_mu_g(mu: float) -> None:
    cube = load_object("cube").with_properties(mu=mu)
    stay, _ = lateral(cube, 0.8 * mu * G, 0.5)
    assert stay < 2e-3, f"mu {mu}: a = 0.8 mu g, object moved {stay * 1e3:.4f} mm on the tray in 0.5 s (< 2)"
    slip, _ = lateral(cube, 1.2 * mu * G, 0.5)
    want = 0.5 * (1.2 * mu * G - mu * G) * 0.25  # relative motion at (a - mu g) for 0.5 s
    assert slip > 0.01, f"mu {mu}: a = 1.2 mu g, object slipped only {slip * 1e3:.2f} mm in 0.5 s (> 10)"
    assert abs(slip - want) < 0.05 * want, (
        f"mu {mu}: slipped {slip * 1e3:.2f} mm, Coulomb friction predicts {want * 1e3:.2f} mm (5 %)"
    )


TALL = [
    ObjectSpec("tall_box", "box", (0.04, 0.04, 0.16), 0.1, 0.8),  # threshold 0.02 / 0.08 = 0.25
    ObjectSpec("tall_cylinder", "cylinder", (0.04, 0.04, 0.16), 0.1, 0.8),  # rim radius / 0.08
    ObjectSpec("top_heavy", "box", (0.05, 0.05, 0.12), 0.15, 0.8, com_offset=(0.0, 0.0, 0.03)),  # 0.025/0.09
]


@pytest.mark.parametrize("obj", TALL, ids=[o.name for o in TALL])
def test_tipping_at_the_analytic_threshold(obj: ObjectSpec) -> None:
    threshold = (obj.size[0] / 2.0) / float(obj.com[2])  # a / g at which the CoM torque tips it
    assert threshold < 0.5 * obj.mu, f"{obj.name}: threshold {threshold} must be well below mu {obj.mu}"
    slip, tilt = lateral(obj, 0.8 * threshold * G, 1.0)
    assert tilt < 1.0 and slip < 1e-3, (
        f"{obj.name}: a/g = 0.8 x {threshold:.3f}: tilted {tilt:.3f} deg, moved {slip * 1e3:.3f} mm (must stay)"
    )
    _, tilt = lateral(obj, 1.2 * threshold * G, 1.0)
    assert tilt > 30.0, f"{obj.name}: a/g = 1.2 x {threshold:.3f}: tilted only {tilt:.2f} deg in 1 s (must tip)"
