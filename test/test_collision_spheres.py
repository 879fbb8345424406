"""Collision spheres and the motion bounds: the batched sphere kinematics against Pinocchio, the
shipped sphere file, the check of sent knots (box and table), the rollout cost."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pinocchio as pin
import pytest
import torch

from cvmpc_ros.control.motion_bounds import BoundsCost, MotionBounds, MotionBoundsConfig
from cvmpc_ros.control.workspace import Workspace, load_workspace
from cvmpc_ros.errors import ConfigError
from cvmpc_ros.robot.collision_spheres import FRAMES, Sphere, SphereKinematics, load_spheres
from cvmpc_ros.robot.model import build_panda_model


@pytest.fixture(scope="module")
def panda():  # type: ignore[no-untyped-def]
    return build_panda_model()


def _random_q(panda, rng, n):  # type: ignore[no-untyped-def]
    lo, hi = panda.q_lower, panda.q_upper
    return rng.uniform(lo, hi, size=(n, 7))


@pytest.mark.parametrize("robot", ["panda", "fr3"])
def test_sphere_centres_match_pinocchio(robot: str) -> None:
    """Every sphere of the shipped file, on every frame kind, at 50 random configurations of each
    robot profile: the batched torch centres equal Pinocchio's frame placements applied to the local
    centres (float64 to 1e-12, float32 to 1e-5 m); the joint frames equal Pinocchio's oMi."""
    from cvmpc_ros.robot.model import build_robot_model

    panda = build_robot_model(robot)
    rng = np.random.default_rng(3)
    spheres = load_spheres()
    assert {s.frame for s in spheres} == set(FRAMES)  # the shipped file uses every frame kind
    kin = SphereKinematics(panda, spheres)
    kin32 = SphereKinematics(panda, spheres, dtype=torch.float32)
    model, data = panda.model, panda.model.createData()
    hand = model.getFrameId(panda.config.tray.parent_frame)
    fid = {**{f"joint{i}": None for i in range(1, 8)}, "hand": hand, "tray": panda.tray_frame_id}
    q = _random_q(panda, rng, 50)
    ours = kin.centers(torch.tensor(q)).numpy()
    ours32 = kin32.centers(torch.tensor(q, dtype=torch.float32)).numpy()
    R, p = kin.joint_frames(torch.tensor(q))
    assert ours.shape == (50, len(spheres), 3)
    for m in range(len(q)):
        pin.forwardKinematics(model, data, q[m])
        pin.updateFramePlacements(model, data)
        for i in range(7):
            np.testing.assert_allclose(R[m, i].numpy(), data.oMi[i + 1].rotation, atol=1e-12)
            np.testing.assert_allclose(p[m, i].numpy(), data.oMi[i + 1].translation, atol=1e-12)
        for s, sphere in enumerate(spheres):
            f = fid[sphere.frame]
            M = data.oMi[int(sphere.frame[5:])] if f is None else data.oMf[f]
            ref = M.act(np.array(sphere.center))
            np.testing.assert_allclose(ours[m, s], ref, atol=1e-12)
            np.testing.assert_allclose(ours32[m, s], ref, atol=1e-5)
    # leading shapes
    assert kin.centers(torch.tensor(q).reshape(5, 10, 7)).shape == (5, 10, len(spheres), 3)
    with pytest.raises(ValueError, match="last dimension 7"):
        kin.centers(torch.zeros(3, 6, dtype=torch.float64))


@pytest.mark.parametrize("robot", ["panda", "fr3"])
def test_spheres_cover_the_arm_and_bound_the_tray_from_below(robot: str) -> None:
    """The shipped cover has no gap along the arm of either profile: at random configurations every
    point on the segments between consecutive joint origins from the shoulder to the flange, and on
    to the hand, lies inside some sphere; and no point of the tray plate (its 8 box corners) is lower
    than the lowest bottom of the tray's spheres."""
    from cvmpc_ros.robot.model import build_robot_model

    panda = build_robot_model(robot)
    rng = np.random.default_rng(4)
    spheres = load_spheres()
    kin = SphereKinematics(panda, spheres)
    hand = SphereKinematics(panda, (Sphere("hand", (0.0, 0.0, 0.0), 0.0),))
    sx, sy, sz = panda.config.tray.size
    corners = [Sphere("tray", (x * sx / 2, y * sy / 2, z), 0.0) for x in (-1, 1) for y in (-1, 1) for z in (0.0, -sz)]
    plate = SphereKinematics(panda, tuple(corners))
    q = torch.tensor(_random_q(panda, rng, 40))
    c, r = kin.centers(q).numpy(), kin.radii.numpy()
    _, p = kin.joint_frames(q)
    p = p.numpy()
    h = hand.centers(q).numpy()[:, 0]
    low_plate = plate.centers(q).numpy()[..., 2].min(-1)
    is_tray = np.array([s.frame == "tray" for s in spheres])
    s = np.linspace(0.0, 1.0, 21)[:, None]
    for m in range(len(q)):
        chain = [*(p[m, i] for i in range(1, 7)), h[m]]  # shoulder (joint 2) .. flange (joint 7), hand
        for a, b in itertools.pairwise(chain):
            for x in a + s * (b - a):
                assert np.min(np.linalg.norm(c[m] - x, axis=1) - r) <= 1e-9, x
        assert np.min(c[m, is_tray, 2] - r[is_tray]) <= low_plate[m] + 1e-9


def test_load_spheres_rejects_bad_entries(tmp_path) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "c.yaml"
    bad.write_text("spheres:\n  - {frame: link9, center: [0, 0, 0], radius: 0.1}\n")
    with pytest.raises(ConfigError, match="link9") as e:
        load_spheres(bad)
    assert e.value.field == "spheres[0].frame"
    bad.write_text("spheres:\n  - {frame: tray, center: [0, 0], radius: 0.1}\n")
    with pytest.raises(ConfigError, match="3 numbers"):
        load_spheres(bad)
    bad.write_text("spheres:\n  - {frame: tray, center: [0, 0, 0], radius: -0.1}\n")
    with pytest.raises(ConfigError, match=">= 0"):
        load_spheres(bad)


def _tray_z(panda, q):  # type: ignore[no-untyped-def]
    return panda.tray_state(q, np.zeros(7), np.zeros(7))["p"]


def test_bounds_check_names_the_first_knot_out(panda) -> None:  # type: ignore[no-untyped-def]
    """A straight joint-space path from the centre start: inside the box and above the table, ''.
    Lower the workspace's far face / raise the table until the path crosses them: the check names
    the first knot that does and by how much; a path that starts outside may move back in."""
    ws = load_workspace()
    q0 = panda.config.home_q("center")
    q1 = q0 + np.array([0.0, 0.3, 0.0, 0.2, 0.0, 0.0, 0.0])
    path = q0 + np.linspace(0.0, 1.0, 11)[:, None] * (q1 - q0)
    zs = np.array([_tray_z(panda, q)[2] for q in path])
    assert zs[-1] < zs[0] - 0.05  # the path goes down
    ok = MotionBounds(MotionBoundsConfig(), panda, load_spheres(),
                      Workspace(lower=(0.0, -1.0, zs.min() - 0.1), upper=(1.5, 1.0, 1.5)))
    assert ok.check(path) == ""
    # the box's floor 5 cm above the path's end (margin 1 cm): the first knot below floor - margin
    floor = zs[-1] + 0.05
    box = MotionBounds(MotionBoundsConfig(box_margin=0.01, table_height=-1.0), panda, load_spheres(),
                       Workspace(lower=(0.0, -1.0, floor), upper=(1.5, 1.0, 1.5)))
    why = box.check(path, times=np.arange(11) * 0.02)
    j = int(np.argmax(zs < floor - 0.01))
    assert why.startswith(f"knot {j} (+{j * 0.02:.2f} s)") and "outside the workspace box" in why, why
    assert f" {(floor - zs[j]) * 1e3:.1f} mm outside" in why and "box_margin 10 mm)" in why, why
    # starting outside (5 cm) and moving back in is allowed, and out again up to the margin beyond
    # where it began, but no further; measured from an explicit reference (the loop's), the same
    assert box.check(path[::-1]) == ""
    further = q0 + np.linspace(0.0, 1.3, 14)[:, None] * (q1 - q0)
    z_far = np.array([_tray_z(panda, q)[2] for q in further])
    bad = int(np.argmax(z_far < zs[-1] - 0.01))  # the first knot more than 1 cm below where it began
    assert 10 < bad < len(further)
    assert box.check(np.concatenate([path[::-1], further[:bad]])) == ""
    why = box.check(np.concatenate([path[::-1], further]))
    assert why.startswith(f"knot {11 + bad}:") and "of the 50 mm where the motion began" in why, why
    ref = box.reference(path[-1])
    assert abs(ref[0] - 0.05) < 1e-9
    assert box.check(further[5:], ref=ref) == why.replace(f"knot {11 + bad}", f"knot {bad - 5}")
    assert "outside" in box.check(further[10:], ref=box.reference(path[0]))  # from an inside reference
    # the table between the lowest points of the moving spheres at the start and at the end, so that
    # the downward path comes too near it; the column of link 1 and the shoulder, which do not move
    # down (the link-1 spheres and the one at the shoulder joint), are below that table from the start:
    # allowed, as they go no deeper
    kin = SphereKinematics(panda, load_spheres())
    bottoms = (kin.centers(torch.tensor(path))[..., 2] - kin.radii).numpy()  # (n, S)
    moving = np.array([not (s.frame == "joint1" or (s.frame == "joint2" and not any(s.center)))
                       for s in load_spheres()])
    low = bottoms[:, moving].min(-1)
    assert low[-1] < low[0] - 0.02 and bottoms[0, ~moving].max() < (low[0] + low[-1]) / 2.0
    np.testing.assert_allclose(bottoms[:, ~moving], bottoms[:1, ~moving].repeat(len(path), 0), atol=1e-12)
    floor = float(low[0] + low[-1]) / 2.0
    table = MotionBounds(MotionBoundsConfig(table_height=floor - 0.02, table_clearance=0.02, box_margin=0.5),
                         panda, load_spheres(), ws)
    why = table.check(path)
    j = int(np.argmax(low < floor))
    assert why.startswith(f"knot {j}:") and "too near the table" in why and "clearance 20 mm" in why, why
    assert table.check(path[:j]) == ""
    box_j, depth_j = table.excursions(path[j:j + 1])
    assert box_j[0] == 0.0 and f"{depth_j[0, moving].max() * 1e3:.1f} mm" in why


def test_bounds_cost_is_zero_inside_and_grows_outside(panda) -> None:  # type: ignore[no-untyped-def]
    from cvmpc_ros.control.trajectory import RolloutTrajectory
    from cvmpc_ros.robot.kinematics import TrayKinematics

    ws = load_workspace()
    kin = TrayKinematics(panda, dtype=torch.float64)
    q0 = panda.config.home_q("center")
    q = torch.tensor(np.stack([q0, q0 + np.array([0.0, 0.3, 0.0, 0.2, 0.0, 0.0, 0.0])]))[None]  # (1, 2, 7)
    st = kin(q, torch.zeros_like(q), torch.zeros_like(q))
    traj = RolloutTrajectory(q=q, dq=torch.zeros_like(q), ddq=torch.zeros_like(q), tray=st,
                             dt=torch.full((2,), 0.02, dtype=torch.float64),
                             t=torch.tensor([0.02, 0.04], dtype=torch.float64), goal=st.p[0, 0])
    inside = BoundsCost(MotionBounds(MotionBoundsConfig(), panda, load_spheres(), ws), dtype=torch.float64)
    assert torch.equal(inside(traj), torch.zeros(1, 2, dtype=torch.float64))
    z0, z1 = float(st.p[0, 0, 2]), float(st.p[0, 1, 2])
    high_floor = Workspace(lower=(0.0, -1.0, z1 + 0.02), upper=(1.5, 1.0, 1.5))
    cost = BoundsCost(MotionBounds(MotionBoundsConfig(cost_weight=10.0), panda, load_spheres(), high_floor),
                      dtype=torch.float64)(traj)
    np.testing.assert_allclose(cost[0, 1].item(), 2 * 10.0 * 0.02 ** 2, rtol=1e-9)  # at rest: stop = p
    assert cost[0, 0].item() == 0.0 if z0 >= z1 + 0.02 else cost[0, 0].item() > 0.0
    # both states below the box's floor: the first is the reference, only the further drop is priced
    above = Workspace(lower=(0.0, -1.0, z0 + 0.05), upper=(1.5, 1.0, 1.5))
    rel = BoundsCost(MotionBounds(MotionBoundsConfig(cost_weight=10.0), panda, load_spheres(), above),
                     dtype=torch.float64)(traj)
    assert z1 < z0 and rel[0, 0].item() == 0.0
    np.testing.assert_allclose(rel[0, 1].item(), 2 * 10.0 * (z0 - z1) ** 2, rtol=1e-9)
    # inside the box, moving down at 0.5 m/s: its stopping point 0.25 / (2 a) lower is priced
    cfg = MotionBoundsConfig(cost_weight=10.0)
    lower = Workspace(lower=(0.0, -1.0, z0 - 0.03), upper=(1.5, 1.0, 1.5))
    moving = dataclasses.replace(traj, tray=st._replace(v=torch.tensor([0.0, 0.0, -0.5],
                                                                       dtype=torch.float64).expand(1, 2, 3)))
    c = BoundsCost(MotionBounds(cfg, panda, load_spheres(), lower), dtype=torch.float64)(moving)
    below = max(0.0, (z0 - 0.03) - (z0 - 0.25 / (2 * cfg.stop_deceleration)))
    assert below > 0.05  # the state itself is 3 cm inside, its stopping point 6.6 cm outside
    np.testing.assert_allclose(c[0, 0].item(), 10.0 * below ** 2, rtol=1e-9)
    # the table just under the tray plate: its spheres below the floor are priced
    table = BoundsCost(MotionBounds(MotionBoundsConfig(table_height=z1 - 0.01, table_clearance=0.0), panda,
                                    load_spheres(), ws), dtype=torch.float64)(traj)
    assert table[0, 1].item() > 0.0
