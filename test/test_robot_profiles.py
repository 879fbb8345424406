"""Robot profiles (config/robots/): loading, the FR3's model against Franka's DH parameters, its
limits in the safety filter, a running robot's robot_description as the model source, bad profiles."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from cvmpc_ros.control.safety import SafetyConfig, SafetyFilter
from cvmpc_ros.control.workspace import load_workspace
from cvmpc_ros.errors import ConfigError, NotFoundError
from cvmpc_ros.paths import config_dir
from cvmpc_ros.robot.config import RobotConfig, load_robot_config, robot_names
from cvmpc_ros.robot.model import RobotModel, build_robot_model
from sim_bridge.scene import build_scene

#: Franka's published FR3 kinematics (the "Denavit-Hartenberg parameters" table of Franka's
#: documentation, Craig's convention): per joint a_{i-1} [m], d_i [m], alpha_{i-1} [rad]; then the
#: flange (d = 0.107 m) and the hand (rotated -pi/4 about the flange's z axis).
FR3_DH = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
)
FLANGE_D = 0.107
HAND_YAW = -np.pi / 4


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x: float, y: float, z: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def dh_hand(q: np.ndarray) -> np.ndarray:
    """(4, 4) base <- hand of the FR3 by the modified DH chain (independent of any URDF)."""
    t = np.eye(4)
    for (a, d, alpha), th in zip(FR3_DH, q, strict=True):
        t = t @ _rot_x(alpha) @ _trans(a, 0, 0) @ _rot_z(th) @ _trans(0, 0, d)
    return t @ _trans(0, 0, FLANGE_D) @ _rot_z(HAND_YAW)


@pytest.fixture(scope="module")
def fr3() -> RobotModel:
    return build_robot_model("fr3")


def _frame(m: RobotModel, name: str, q: np.ndarray) -> pin.SE3:
    data = m.model.createData()
    pin.framesForwardKinematics(m.model, data, q)
    return data.oMf[m.model.getFrameId(name)]


# ------------------------------------------------------------------------------------------ load
def test_profiles_load_by_name_and_path() -> None:
    assert {"panda", "fr3"} <= set(robot_names())
    panda, fr3 = load_robot_config(), load_robot_config("fr3")
    assert panda.name == "panda" and panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.tray.parent_frame == "panda_hand" and panda.base_frame == "panda_link0"
    assert fr3.name == "fr3" and fr3.joint_names == tuple(f"fr3_joint{i}" for i in range(1, 8))
    assert fr3.tray.parent_frame == "fr3_hand" and fr3.base_frame == "fr3_link0"
    assert load_robot_config(config_dir() / "robots" / "fr3.yaml") == fr3
    lim = fr3.limits
    assert lim.acceleration == (10.0,) * 7 and lim.jerk == (5000.0,) * 7
    assert lim.velocity == (2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26) and lim.torque == (87.0,) * 4 + (12.0,) * 3
    assert lim.position_velocity is not None and panda.limits.position_velocity is None
    # the tray sits on the hand exactly as on the Panda
    assert (fr3.tray.xyz, fr3.tray.rotation, fr3.tray.size, fr3.tray.mass) == (
        panda.tray.xyz, panda.tray.rotation, panda.tray.size, panda.tray.mass)
    with pytest.raises(NotFoundError, match="available: fr3, panda"):
        load_robot_config("ur5")


def test_arm_prefix_renames_every_name() -> None:
    cfg = load_robot_config("fr3", arm_prefix="left_fr3_")
    m = build_robot_model(cfg)
    assert [m.model.names[i] for i in range(1, 8)] == [f"left_fr3_joint{i}" for i in range(1, 8)]
    assert m.model.existFrame("left_fr3_hand") and m.model.existFrame("left_fr3_link0")
    assert not any(f.name.startswith("fr3_") for f in m.model.frames)
    q = cfg.home_q("center")
    ref = build_robot_model("fr3")
    assert np.allclose(m.tray_state(q, np.zeros(7), np.zeros(7))["p"], ref.tray_state(q, np.zeros(7), np.zeros(7))["p"])
    scene = build_scene("cube", cfg)
    names = [scene.model.joint(int(i)).name for i in range(7)]
    assert names == list(cfg.joint_names)
    with pytest.raises(ConfigError, match="prefix"):
        load_robot_config("fr3", arm_prefix="a b")


# ------------------------------------------------------------------------------- FR3 kinematics
def test_fr3_model_matches_franka_dh_parameters(fr3: RobotModel, rng: np.random.Generator) -> None:
    """The URDF model (franka-sim's franka_description FR3 + the added hand) against a DH chain
    written from Franka's documentation, at random configurations over the whole range."""
    worst_p = worst_r = 0.0
    for _ in range(200):
        q = rng.uniform(fr3.q_lower, fr3.q_upper)
        ours = _frame(fr3, "fr3_hand", q)
        ref = dh_hand(q)
        worst_p = max(worst_p, float(np.abs(ours.translation - ref[:3, 3]).max()))
        worst_r = max(worst_r, float(np.abs(ours.rotation - ref[:3, :3]).max()))
    assert worst_p < 1e-9 and worst_r < 1e-9, f"FK vs DH: position {worst_p:.2e} m, rotation {worst_r:.2e}"
    # the tray: the profile's mounting on that hand
    q = fr3.config.home_q("center")
    tray = fr3.tray_state(q, np.zeros(7), np.zeros(7))
    mount = np.eye(4)
    mount[:3, :3], mount[:3, 3] = fr3.config.tray.rotation_matrix(), fr3.config.tray.xyz
    expected = dh_hand(q) @ mount
    assert np.allclose(tray["p"], expected[:3, 3], atol=1e-12) and np.allclose(tray["R"], expected[:3, :3], atol=1e-12)


def test_fr3_limits_agree_with_its_urdf(fr3: RobotModel) -> None:
    """The profile's position-dependent velocity limit is the URDF's <position_based_velocity_limits>
    (same numbers, same position limits), and the datasheet range lies inside the URDF's."""
    root = ET.fromstring(fr3.config.urdf.read_text())
    joints = {j.get("name"): j for j in root.iter("joint")}
    pv = fr3.config.limits.position_velocity
    assert pv is not None
    for i in range(7):
        j = joints[f"joint{i + 1}"]
        lim, pbv = j.find("limit"), j.find("position_based_velocity_limits")
        assert lim is not None and pbv is not None
        assert float(pbv.get("velocity_offset", "nan")) == pytest.approx(pv.offset[i])
        assert float(pbv.get("deceleration_limit", "nan")) == pytest.approx(pv.deceleration[i])
        assert float(lim.get("lower", "nan")) == pytest.approx(pv.lower[i])
        assert float(lim.get("upper", "nan")) == pytest.approx(pv.upper[i])
        assert float(lim.get("velocity", "nan")) == pytest.approx(fr3.config.limits.velocity[i])
        assert pv.lower[i] < fr3.q_lower[i] < fr3.q_upper[i] < pv.upper[i]


def test_workspace_reachable_with_a_level_tray(robot_model: RobotModel) -> None:
    """Every corner of the shared goal box is reached with a level tray inside the robot's position
    range (less the safety filter's margin): damped least squares on position + tray normal."""
    m = robot_model
    ws = load_workspace()
    margin = SafetyConfig().position_margin
    lo, hi = m.q_lower + margin, m.q_upper - margin
    corners = [np.array([x, y, z]) for x in (ws.lower[0], ws.upper[0]) for y in (ws.lower[1], ws.upper[1])
               for z in (ws.lower[2], ws.upper[2])]
    zero = np.zeros(7)
    for goal in corners:
        q = m.config.home_q("center").copy()
        for _ in range(300):
            st = m.tray_state(q, zero, zero)
            n = st["R"][:, 2]
            err = np.concatenate([goal - st["p"], np.cross(n, [0.0, 0.0, 1.0])[:2]])
            if np.linalg.norm(err) < 1e-6:
                break
            J = st["J"]
            # d(n x e_z)/dq = -(e_z x ...) : rows 0, 1 of -[e_z]x J_w x n
            Jn = -np.cross(np.cross(J[3:].T, n), [0.0, 0.0, 1.0]).T[:2]
            A = np.vstack([J[:3], Jn])
            q = np.clip(q + A.T @ np.linalg.solve(A @ A.T + 1e-4 * np.eye(5), err), lo, hi)
        st = m.tray_state(q, zero, zero)
        tilt = float(np.degrees(np.arccos(np.clip(st["R"][2, 2], -1, 1))))
        assert np.linalg.norm(goal - st["p"]) < 1e-4 and tilt < 0.1, (
            f"{m.config.name}: corner {goal} not reached level: {st['p']}, tilt {tilt:.2f} deg")


# ---------------------------------------------------------------------------------- safety filter
def test_fr3_position_dependent_velocity_limit_holds_on_every_command(fr3: RobotModel,
                                                                      rng: np.random.Generator) -> None:
    """Random requests far beyond the limits, from random states near the position limits: every
    command's velocity lies within the FR3 bound at the command's own position, and the bound is
    what limits it (a filter with the constant limit alone goes past it)."""
    lim = fr3.config.limits
    pv = lim.position_velocity
    assert pv is not None
    cfg = SafetyConfig()
    filt = SafetyFilter(cfg, lim, fr3.q_lower, fr3.q_upper)
    const = SafetyFilter(cfg, dataclasses.replace(lim, position_velocity=None), fr3.q_lower, fr3.q_upper)
    worst = 0.0
    for episode in range(40):
        filt.reset()
        q = fr3.config.home_q("center")
        dq = np.zeros(7)
        sign = 1.0 if episode % 2 == 0 else -1.0
        for _ in range(150):
            req = sign * 30.0 + rng.normal(0.0, 20.0, 7)  # pushes every joint towards one end
            c = filt(q, dq, req)
            b_lo, b_hi = pv.bounds(c.q, np.array(lim.velocity))
            worst = max(worst, float(np.max(c.dq - cfg.velocity_fraction * b_hi)),
                        float(np.max(cfg.velocity_fraction * b_lo - c.dq)))
            q, dq = c.q, c.dq
    assert worst <= 1e-9, f"FR3 position-dependent velocity limit exceeded by {worst:.3e} rad/s"

    # It binds: joint 2 driven to its upper limit with the constant limit alone moves faster near the
    # limit than the FR3 allows (deceleration 2.585 rad/s^2 < the 10 rad/s^2 the filter brakes with).
    excess = {}
    for name, f in (("fr3", filt), ("constant", const)):
        f.reset()
        q, dq = fr3.config.home_q("center"), np.zeros(7)
        e = -np.inf
        for _ in range(300):
            c = f(q, dq, np.array([0.0, 100.0, 0, 0, 0, 0, 0]))
            q, dq = c.q, c.dq
            e = max(e, float(dq[1] - cfg.velocity_fraction * pv.bounds(q, np.array(lim.velocity))[1][1]))
        excess[name] = e
        assert q[1] <= filt.hi[1] + 1e-12 and abs(dq[1]) < 1e-6
    assert excess["fr3"] <= 1e-9 < 0.1 < excess["constant"], f"bound excess per filter [rad/s]: {excess}"
    lo, hi = filt.velocity_bounds(np.array(pv.upper))
    assert np.all(hi == 0.0) and np.all(lo < 0.0), "at the upper position limit only motion away is allowed"


# ---------------------------------------------------------------------------- robot_description
def _description(prefix: str = "fr3_", fingers: bool = True) -> str:
    """A running FR3's robot_description: franka_description's URDF with the arm id prefix and the
    hand with its two finger joints (as franka_ros2 publishes it)."""
    cfg = load_robot_config("fr3")
    root = ET.fromstring(cfg.urdf.read_text())
    for el in root.iter():
        for key in ("name", "link"):
            if el.tag in ("link", "joint", "parent", "child") and el.get(key):
                el.set(key, prefix + str(el.get(key)))
    ET.SubElement(root, "link", name=f"{prefix}hand")
    j = ET.SubElement(root, "joint", name=f"{prefix}hand_joint", type="fixed")
    ET.SubElement(j, "parent", link=f"{prefix}link8")
    ET.SubElement(j, "child", link=f"{prefix}hand")
    ET.SubElement(j, "origin", xyz="0 0 0", rpy=f"0 0 {HAND_YAW!r}")
    inertial = ET.SubElement(root.find(f"link[@name='{prefix}hand']"), "inertial")  # type: ignore[arg-type]
    ET.SubElement(inertial, "mass", value="0.73")
    ET.SubElement(inertial, "inertia", ixx="0.001", iyy="0.0025", izz="0.0017", ixy="0", ixz="0", iyz="0")
    if fingers:
        for k, axis in ((1, "0 1 0"), (2, "0 -1 0")):
            link = ET.SubElement(root, "link", name=f"{prefix}finger{k}")
            inertial = ET.SubElement(link, "inertial")
            ET.SubElement(inertial, "mass", value="0.015")
            ET.SubElement(inertial, "inertia", ixx="2e-6", iyy="2e-6", izz="1e-6", ixy="0", ixz="0", iyz="0")
            fj = ET.SubElement(root, "joint", name=f"{prefix}finger_joint{k}", type="prismatic")
            ET.SubElement(fj, "parent", link=f"{prefix}hand")
            ET.SubElement(fj, "child", link=f"{prefix}finger{k}")
            ET.SubElement(fj, "origin", xyz="0 0 0.0584", rpy="0 0 0")
            ET.SubElement(fj, "axis", xyz=axis)
            ET.SubElement(fj, "limit", effort="100", lower="0", upper="0.04", velocity="0.2")
    return ET.tostring(root, encoding="unicode")


def test_robot_description_string_is_a_model_source(fr3: RobotModel, rng: np.random.Generator) -> None:
    cfg = load_robot_config("fr3", robot_description=_description())
    assert cfg.urdf_label == "robot_description"
    m = build_robot_model(cfg)
    assert m.nq == 7 and [m.model.names[i] for i in range(1, 8)] == list(cfg.joint_names)
    zero = np.zeros(7)
    for _ in range(20):
        q = rng.uniform(fr3.q_lower, fr3.q_upper)
        a, b = m.tray_state(q, zero, zero), fr3.tray_state(q, zero, zero)
        assert np.allclose(a["p"], b["p"], atol=1e-12) and np.allclose(a["R"], b["R"], atol=1e-12)
    scene = build_scene("cube", cfg)  # MuJoCo compiles the same text
    assert [scene.model.joint(int(i)).name for i in range(7)] == list(cfg.joint_names)
    # a description without the hand's fingers, and one whose hand the profile adds
    build_robot_model(load_robot_config("fr3", robot_description=_description(fingers=False)))


def test_robot_description_with_other_names_is_a_clear_error() -> None:
    cfg = load_robot_config("fr3", robot_description=_description(prefix="left_"))
    with pytest.raises(ConfigError) as info:
        build_robot_model(cfg)
    msg = str(info.value)
    assert info.value.field == "robot_description" and "fr3_joint1" in msg and "left_joint1" in msg, msg
    # with the matching arm_prefix it loads
    ok = build_robot_model(load_robot_config("fr3", arm_prefix="left_", robot_description=_description("left_")))
    assert ok.config.joint_names[0] == "left_joint1"
    with pytest.raises(ConfigError, match="empty"):
        load_robot_config("fr3", robot_description="  ")
    with pytest.raises(ConfigError) as bad:
        build_robot_model(load_robot_config("panda", robot_description="<robot name='x'><link"))
    assert bad.value.field == "robot_description"


# ------------------------------------------------------------------------------------ bad files
def _write_variant(tmp_path: Path, robot: str, edit) -> Path:  # type: ignore[no-untyped-def]
    data = yaml.safe_load((config_dir() / "robots" / f"{robot}.yaml").read_text())
    edit(data)
    p = tmp_path / f"{robot}_variant.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize(("robot", "edit", "field"), [
    ("fr3", lambda d: d["robot"].__setitem__("joint_names", ["joint1"] * 7), "robot.joint_names"),
    ("fr3", lambda d: d["robot"].__setitem__("joint_names", ["joint1", "joint2"]), "robot.joint_names"),
    ("fr3", lambda d: d["limits"].__setitem__("position_lower", [3.0] * 7), "limits.position_upper[0]"),
    ("fr3", lambda d: d["limits"].pop("position_upper"), "limits.position_upper"),
    ("fr3", lambda d: d["limits"]["position_velocity"].__setitem__("deceleration", [0.0] * 7),
     "limits.position_velocity.deceleration[0]"),
    ("fr3", lambda d: d["limits"]["position_velocity"].__setitem__("offset", [-0.1] * 7),
     "limits.position_velocity.offset[0]"),
    ("fr3", lambda d: d["home"].__setitem__("left", [0.0] * 7), "home.left"),  # joint 6 below 0.5445
    ("fr3", lambda d: d["robot"]["hand"].__setitem__("mass", -1.0), "robot.hand.mass"),
    ("fr3", lambda d: d["robot"]["hand"].__setitem__("parent", "link9"), "robot.hand.parent"),
    ("fr3", lambda d: d["robot"].__setitem__("urdf", "x.urdf"), "robot.urdf"),
    ("panda", lambda d: d["robot"].__setitem__("arm_prefix", "franka/"), "robot.arm_prefix"),
    ("panda", lambda d: d["tray"].__setitem__("parent_frame", "palm"), "tray.parent_frame"),
])
def test_bad_profile_names_field_and_file(tmp_path: Path, robot: str, edit, field: str) -> None:  # type: ignore[no-untyped-def]
    p = _write_variant(tmp_path, robot, edit)
    with pytest.raises(ConfigError) as info:
        build_robot_model(load_robot_config(p))
    assert info.value.field == field and info.value.path == p, f"{info.value!r}: field {info.value.field}"


def test_profile_urdf_package_not_installed(tmp_path: Path) -> None:
    p = _write_variant(tmp_path, "fr3", lambda d: d["robot"]["urdf_package"].__setitem__(
        "distribution", "no-such-robot-package"))
    with pytest.raises(NotFoundError, match="no-such-robot-package"):
        load_robot_config(p)


def test_robot_config_alias() -> None:
    from cvmpc_ros.robot.config import PandaConfig, load_panda_config
    from cvmpc_ros.robot.model import PandaModel, build_panda_model

    assert PandaConfig is RobotConfig and PandaModel is RobotModel
    assert load_panda_config() == load_robot_config("panda") and build_panda_model().config.name == "panda"


# ------------------------------------------------------------------------------- controller node
@pytest.mark.ros
def test_controller_node_builds_the_profile_and_its_robot_description(tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """The controller node's robot / robot_description parameters (a params file, as a launch file
    passes franka_ros2's robot_description): FR3 joint names, the FR3 limits in its safety filter."""
    import rclpy
    from ros_helpers import domain_id

    from cvmpc_ros.nodes.controller_node import ControllerNode, _destroy_reader

    params = tmp_path / "controller.yaml"
    params.write_text(yaml.safe_dump({"controller": {"ros__parameters": {
        "robot": "fr3", "robot_description": _description(), "motion_bounds": False}}}))
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id()))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init(args=["controller", "--ros-args", "--params-file", str(params)])
    try:
        node = ControllerNode()
        try:
            assert node.names == [f"fr3_joint{i}" for i in range(1, 8)]
            assert node.ctl.panda.config.urdf_label == "robot_description"
            assert node.ctl.safety.position_velocity is not None
            upper = node.ctl.panda.config.limits.position_upper
            assert upper is not None and np.allclose(node.ctl.panda.q_upper, upper)
        finally:
            _destroy_reader(node)
            node.destroy_node()
    finally:
        rclpy.try_shutdown()


# ---------------------------------------------------------------------------------- simulation
def test_fr3_scene_tracks_like_the_panda() -> None:
    """The FR3 scene: the profile's joints and datasheet torque limits, no joint friction (the robot
    compensates its own), and the emulated computed-torque loop tracks the fast benchmark motion (cut
    to the FR3's position range) as tightly as the Panda's (< 2 mrad)."""
    from sim_bridge.bench import tracking_report

    cfg = load_robot_config("fr3")
    m = build_scene("cube", cfg).model
    assert [m.joint(i).name for i in range(7)] == list(cfg.joint_names)
    assert np.all(m.dof_frictionloss[:7] == 0.0)
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], cfg.limits.torque)
    r = tracking_report(robot="fr3", tracking="computed_torque")
    err = r["max_error_rad"]
    assert isinstance(err, float) and err < 2e-3 and r["saturated_periods"] == 0, f"FR3 tracking {r}"
