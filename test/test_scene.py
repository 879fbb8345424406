"""The MuJoCo scene: `cvmpc scene` output, keyframe, contacts, and agreement with Pinocchio."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from cvmpc_ros.cli import scene as scene_cli
from cvmpc_ros.cli.main import main
from cvmpc_ros.errors import NotFoundError
from cvmpc_ros.robot.config import load_panda_config
from cvmpc_ros.robot.model import PandaModel
from sim_bridge.joint_controller import JointController, load_joint_controller_config
from sim_bridge.scene import (
    HOME_KEY,
    OBJECT_BODY,
    OBJECT_JOINT,
    TRAY_BODY,
    build_scene,
    object_pose_in_tray,
)


def _cvmpc_scene(*argv: str) -> int:
    """``cvmpc scene ARGV`` in-process (the console script calls the same main)."""
    return main(["scene", *argv])


def _scene_func(*argv: str) -> int:
    """The subcommand's func alone (raises instead of printing), via its register()."""
    parser = argparse.ArgumentParser(prog="cvmpc")
    scene_cli.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["scene", *argv])
    return int(args.func(args))


@pytest.fixture(scope="module")
def xml_model(tmp_path_factory: pytest.TempPathFactory) -> mujoco.MjModel:
    out = tmp_path_factory.mktemp("scene") / "scene.xml"
    assert _cvmpc_scene("--object", "cube", "--out", str(out)) == 0
    assert out.is_file(), f"cvmpc scene did not write {out}"
    return mujoco.MjModel.from_xml_path(str(out))


def _id(m: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(m, kind, name)
    assert i >= 0, f"no {kind.name} named {name!r}"
    return int(i)


def test_cli_writes_loadable_xml(xml_model: mujoco.MjModel) -> None:
    m = xml_model
    _id(m, mujoco.mjtObj.mjOBJ_BODY, TRAY_BODY)
    ob = _id(m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
    oj = _id(m, mujoco.mjtObj.mjOBJ_JOINT, OBJECT_JOINT)
    assert m.jnt_type[oj] == mujoco.mjtJoint.mjJNT_FREE, f"object joint type {m.jnt_type[oj]}"
    assert m.jnt_bodyid[oj] == ob, "free joint not on the object body"
    _id(m, mujoco.mjtObj.mjOBJ_KEY, HOME_KEY)
    assert m.opt.timestep == pytest.approx(0.001), f"timestep {m.opt.timestep}"
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC, f"cone {m.opt.cone}"
    assert m.opt.impratio >= 10, f"impratio {m.opt.impratio}"
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
    assert names == [f"panda_joint{i}" for i in range(1, 8)] + [OBJECT_JOINT], f"joints: {names}"
    assert m.nu == 7, f"{m.nu} actuators"


def test_cli_prints_and_rejects_unknown_object(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.xml"
    assert _cvmpc_scene("--object", "can", "--out", str(out)) == 0
    printed = capsys.readouterr().out
    assert str(out) in printed and "can" in printed, f"printed: {printed!r}"
    rc = _cvmpc_scene("--object", "no_such_object", "--out", str(tmp_path / "x.xml"))
    err = capsys.readouterr().err
    assert rc == 2 and "no_such_object" in err and "cube" in err, f"rc {rc}, stderr {err!r}"
    assert not (tmp_path / "x.xml").exists(), "wrote a file for an unknown object"
    with pytest.raises(NotFoundError):
        _scene_func("--object", "no_such_object", "--out", str(tmp_path / "x.xml"))


def test_xml_mesh_paths_are_absolute(tmp_path: Path) -> None:
    out = tmp_path / "scene.xml"
    _cvmpc_scene("--out", str(out))
    files = re.findall(r'file="([^"]+)"', out.read_text())
    assert files, "no meshes in the scene"
    for f in files:
        assert Path(f).is_absolute() and Path(f).is_file(), f"mesh path {f} not an existing absolute path"


def test_only_tray_object_contacts(xml_model: mujoco.MjModel, rng: np.random.Generator) -> None:
    m = xml_model
    assert not np.any(m.geom_contype) and not np.any(m.geom_conaffinity), "some geom collides by contype"
    tray_geom = _id(m, mujoco.mjtObj.mjOBJ_GEOM, "tray_plate")
    ob = _id(m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
    assert m.npair >= 1 and all(m.pair_geom1 == tray_geom), f"pairs: {m.pair_geom1}, {m.pair_geom2}"
    assert all(m.geom_bodyid[m.pair_geom2] == ob), "a pair does not involve the object"
    # even with the arm folded through random configurations, nothing but the pair collides
    d = mujoco.MjData(m)
    lo, hi = m.jnt_range[:7, 0], m.jnt_range[:7, 1]
    for _ in range(20):
        d.qpos[:7] = rng.uniform(lo, hi)
        mujoco.mj_forward(m, d)
        for c in d.contact[: d.ncon]:
            assert c.geom1 == tray_geom and m.geom_bodyid[c.geom2] == ob, f"contact {c.geom1}-{c.geom2}"


def test_home_tray_level_and_object_resting(xml_model: mujoco.MjModel) -> None:
    m = xml_model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, _id(m, mujoco.mjtObj.mjOBJ_KEY, HOME_KEY))
    mujoco.mj_forward(m, d)
    tb = _id(m, mujoco.mjtObj.mjOBJ_BODY, TRAY_BODY)
    ob = _id(m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
    z = d.xmat[tb].reshape(3, 3)[:, 2]
    assert np.linalg.norm(z - [0, 0, 1]) < 1e-3, f"tray z axis at home {z}"
    cfg = load_panda_config()
    assert np.allclose(d.qpos[:7], cfg.home_q("center")), f"home q {d.qpos[:7]}"
    # object on the tray surface, aligned with it
    rt = d.xmat[tb].reshape(3, 3)
    p = rt.T @ (d.xpos[ob] - d.xpos[tb])
    assert np.abs(p).max() < 1e-12, f"object not at the tray centre: {p}"
    # hold the arm at home for 0.5 s with the emulated joint controller
    ctrl = JointController(m, np.arange(7), np.arange(7), load_joint_controller_config(), cfg.limits.torque)
    q0 = d.qpos[:7].copy()
    w0 = d.xpos[ob].copy()
    for _ in range(500):
        mujoco.mj_step1(m, d)
        d.ctrl[:] = ctrl.torque(d, q0, np.zeros(7), np.zeros(7))
        mujoco.mj_step2(m, d)
    mujoco.mj_forward(m, d)
    rt = d.xmat[tb].reshape(3, 3)
    p1 = rt.T @ (d.xpos[ob] - d.xpos[tb])
    moved_tray = float(np.linalg.norm(p1 - p))
    moved_world = float(np.linalg.norm(d.xpos[ob] - w0))
    assert moved_tray < 1e-3 and moved_world < 1e-3, (
        f"object moved {moved_tray * 1e3:.4f} mm in the tray frame, {moved_world * 1e3:.4f} mm in the "
        "world in 0.5 s (limit 1 mm)"
    )
    assert d.ncon >= 4, f"object not in contact after settling: {d.ncon} contacts"


def test_tray_pose_matches_pinocchio(xml_model: mujoco.MjModel, panda: PandaModel,
                                     rng: np.random.Generator) -> None:
    m = xml_model
    d = mujoco.MjData(m)
    tb = _id(m, mujoco.mjtObj.mjOBJ_BODY, TRAY_BODY)
    worst_p, worst_r = 0.0, 0.0
    for _ in range(50):
        q = rng.uniform(panda.q_lower, panda.q_upper)
        d.qpos[:7] = q
        mujoco.mj_kinematics(m, d)
        ref = panda.tray_state(q, np.zeros(7), np.zeros(7))
        worst_p = max(worst_p, float(np.linalg.norm(d.xpos[tb] - ref["p"])))
        worst_r = max(worst_r, float(np.abs(d.xmat[tb].reshape(3, 3) - ref["R"]).max()))
    assert worst_p < 1e-6 and worst_r < 1e-9, (
        f"MuJoCo vs Pinocchio tray pose over 50 random q: position {worst_p:.3e} m, rotation {worst_r:.3e}"
    )


def test_fingers_locked_at_config_values() -> None:
    sc = build_scene("cube")
    cfg = sc.panda
    m = sc.model
    for name, _ in cfg.locked_joints:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name) == -1, f"joint {name} still in the scene"
    # finger bodies sit where Pinocchio puts them with the locked values
    import pinocchio as pin

    full = pin.buildModelFromUrdf(str(cfg.urdf))
    data = full.createData()
    q = pin.neutral(full)
    home = cfg.home_q("center")
    for i, n in enumerate(cfg.joint_names):
        q[full.joints[full.getJointId(n)].idx_q] = home[i]
    for n, v in cfg.locked_joints:
        q[full.joints[full.getJointId(n)].idx_q] = v
    pin.forwardKinematics(full, data, q)
    d = mujoco.MjData(m)
    d.qpos[:7] = home
    mujoco.mj_kinematics(m, d)
    for body, joint in (("panda_leftfinger", "panda_finger_joint1"), ("panda_rightfinger", "panda_finger_joint2")):
        ref = data.oMi[full.getJointId(joint)].translation
        got = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)]
        assert np.linalg.norm(got - ref) < 1e-9, f"{body} at {got}, Pinocchio {ref}"


@pytest.mark.parametrize("name", ["puck", "brick", "top_heavy_box"])
def test_objects_rest_in_slide_scene(name: str) -> None:
    sc = build_scene(name, mount="slide")
    m = sc.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, sc.home_key)
    mujoco.mj_forward(m, d)
    p0, _ = object_pose_in_tray(m, d, sc)
    for _ in range(300):
        mujoco.mj_step(m, d)
    p1, q1 = object_pose_in_tray(m, d, sc)
    assert np.linalg.norm(p1 - p0) < 1e-4, f"{name} moved {np.linalg.norm(p1 - p0):.2e} m at rest"
    assert abs(q1[0]) > 1 - 1e-8, f"{name} rotated at rest: quat {q1}"
    mass = m.body_mass[sc.object_body]
    assert mass == pytest.approx(sc.object.mass), f"{name}: mass {mass} vs {sc.object.mass}"
    assert np.allclose(m.body_ipos[sc.object_body], sc.object.com), f"{name}: CoM {m.body_ipos[sc.object_body]}"


def test_xml_compiles_to_the_in_memory_model(xml_model: mujoco.MjModel) -> None:
    m = build_scene("cube").model
    for field in ("body_pos", "body_quat", "body_ipos", "body_iquat", "body_mass", "body_inertia",
                  "key_qpos", "jnt_axis", "jnt_range", "dof_damping", "geom_size", "pair_friction",
                  "pair_solref", "pair_solimp", "actuator_ctrlrange"):
        a, b = getattr(m, field), getattr(xml_model, field)
        assert a.shape == b.shape, f"{field}: shapes {a.shape} vs {b.shape}"
        err = float(np.abs(a - b).max()) if a.size else 0.0
        assert err < 1e-12, f"{field}: XML model differs from build_scene's by {err:.3e}"
