"""The launch files (launch/sim.launch.py, launch/real.launch.py) against the executables they start.

``launch`` / ``launch_ros`` are not installable in this venv, so each launch file is loaded as Python
with small stand-ins for the launch classes it imports (put into ``sys.modules`` for the import only)
that just record what it declares: the arguments, and per node its executable, name, namespace,
condition, parameter files, parameter overrides and remaps. Those are then checked against the
executables themselves, started for real over DDS (a private ROS_DOMAIN_ID, localhost discovery)
with the launch's parameters and remaps: every key of every parameter file and override is a
parameter the node declares (listed through its ~/list_parameters service) and documents (its
--help), the values reach the node (~/get_parameters), and the remapped topics are the ones its
publishers and subscriptions use. Plus the real launch's hardware-safe values, and
config/franka_jtc.yaml against the FR3 profile and the controller.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import types
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml
from ros_helpers import domain_id, ros_client, spin_until, start_node, stop

from cvmpc_ros.nodes.processes import node_command

REPO = Path(__file__).resolve().parents[1]
LAUNCH = REPO / "launch"
#: parameters every rclpy node has without declaring them
BUILTIN = {"use_sim_time", "start_type_description_service"}


# ---------------------------------------------------------------- stand-ins that record the declarations
class LaunchConfiguration:
    def __init__(self, name: str):
        self.name = name


class DeclareLaunchArgument:
    def __init__(self, name: str, default_value: str | None = None, description: str = ""):
        self.name, self.default, self.description = name, default_value, description


class IfCondition:
    def __init__(self, expression: Any):
        self.expression = expression


class ParameterValue:
    def __init__(self, value: Any, value_type: type | None = None):
        self.value, self.value_type = value, value_type


class Node:
    def __init__(self, **kwargs: Any):
        self.kwargs = kwargs


class LaunchDescription:
    def __init__(self, entities: list[Any]):
        self.entities = list(entities)


def _module(name: str, **attrs: Any) -> types.ModuleType:
    m = types.ModuleType(name)
    m.__dict__.update(attrs)
    return m


def load_launch(path: Path, monkeypatch: pytest.MonkeyPatch) -> LaunchDescription:
    """``generate_launch_description()`` of the file at ``path``, with the stand-ins."""
    stand_ins = {
        "launch": _module("launch", LaunchDescription=LaunchDescription),
        "launch.actions": _module("launch.actions", DeclareLaunchArgument=DeclareLaunchArgument),
        "launch.substitutions": _module("launch.substitutions", LaunchConfiguration=LaunchConfiguration),
        "launch.conditions": _module("launch.conditions", IfCondition=IfCondition),
        "launch_ros": _module("launch_ros"),
        "launch_ros.actions": _module("launch_ros.actions", Node=Node),
        "launch_ros.parameter_descriptions": _module("launch_ros.parameter_descriptions",
                                                     ParameterValue=ParameterValue),
        "ament_index_python": _module("ament_index_python"),
        "ament_index_python.packages": _module("ament_index_python.packages",
                                               get_package_share_directory=lambda pkg: str(REPO)),
    }
    for name, mod in stand_ins.items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location(f"launch_file_{path.stem.replace('.', '_')}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    ld = module.generate_launch_description()
    assert isinstance(ld, LaunchDescription)
    return ld


@dataclass
class DeclaredNode:
    """A node of a launch file with its launch arguments substituted."""

    executable: str
    name: str
    namespace: str
    files: list[Path]
    overrides: dict[str, Any]
    remaps: list[tuple[str, str]]
    effective: dict[str, Any] = field(default_factory=dict)  #: the files' values, then the overrides


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def file_parameters(path: Path, node: str) -> dict[str, Any]:
    """The flattened ``ros__parameters`` of ``node`` in a ROS 2 params file (also under ``/**``)."""
    data = yaml.safe_load(path.read_text())
    for key in (node, "/**"):
        sec = data.get(key)
        if isinstance(sec, dict) and key == "/**":
            sec = sec.get(node)
        if isinstance(sec, dict) and "ros__parameters" in sec:
            return _flatten(sec["ros__parameters"])
    raise AssertionError(f"{path} has no ros__parameters for node '{node}'")


def resolve(ld: LaunchDescription, **args: str) -> tuple[dict[str, str], list[DeclaredNode]]:
    """The launch arguments (defaults, then ``args``) and the nodes whose condition holds."""
    declared = {e.name: e for e in ld.entities if isinstance(e, DeclareLaunchArgument)}
    unknown = set(args) - set(declared)
    assert not unknown, f"not launch arguments: {unknown}"
    values = {n: a.default for n, a in declared.items()}
    values.update(args)
    for n, v in values.items():
        assert v is not None, f"launch argument '{n}' has no default"

    def sub(x: Any) -> Any:
        if isinstance(x, LaunchConfiguration):
            assert x.name in values, f"LaunchConfiguration('{x.name}') is not a declared argument"
            return values[x.name]
        if isinstance(x, list):
            return "".join(str(sub(i)) for i in x)
        if isinstance(x, ParameterValue):
            v = sub(x.value)
            if x.value_type is bool:
                assert str(v).lower() in ("true", "false"), v
                return str(v).lower() == "true"
            return x.value_type(v) if x.value_type is not None else v
        return x

    nodes = []
    for e in ld.entities:
        if not isinstance(e, Node):
            continue
        kw = e.kwargs
        cond = kw.get("condition")
        if cond is not None and str(sub(cond.expression)).lower() != "true":
            continue
        files, overrides = [], {}
        for p in kw.get("parameters", []):
            if isinstance(p, dict):
                overrides.update({k: sub(v) for k, v in p.items()})
            else:
                files.append(Path(sub(p)))
        dn = DeclaredNode(executable=kw["executable"], name=kw["name"], namespace=str(sub(kw.get("namespace", ""))),
                          files=files, overrides=overrides,
                          remaps=[(str(sub(a)), str(sub(b))) for a, b in kw.get("remappings", [])])
        assert kw["package"] == "cvmpc_ros"
        for f in files:
            assert f.is_file(), f
            dn.effective.update(file_parameters(f, dn.name))
        dn.effective.update(overrides)
        nodes.append(dn)
    return values, nodes


# ---------------------------------------------------------------- without ROS running
def test_sim_launch_declares_the_bridge_and_the_controller(monkeypatch: pytest.MonkeyPatch) -> None:
    _, nodes = resolve(load_launch(LAUNCH / "sim.launch.py", monkeypatch))
    by = {n.executable: n for n in nodes}
    assert set(by) == {"sim_bridge", "controller"}
    assert by["controller"].files == [REPO / "config" / "controller.yaml"]
    assert by["controller"].effective["use_sim_time"] is True and by["controller"].effective["start_enabled"] is True
    _, nodes = resolve(load_launch(LAUNCH / "sim.launch.py", monkeypatch), sync="true", robot="fr3")
    assert all(n.effective["sync"] is True and n.effective["robot"] == "fr3" for n in nodes)


def test_real_launch_hardware_safe_values_and_remaps(monkeypatch: pytest.MonkeyPatch) -> None:
    ld = load_launch(LAUNCH / "real.launch.py", monkeypatch)
    values, nodes = resolve(ld)
    by = {n.executable: n for n in nodes}
    assert set(by) == {"controller", "recorder"}  # the demonstrator only on request
    assert values["robot"] == "fr3"
    c = by["controller"].effective
    assert by["controller"].files == [REPO / "config" / "controller_real.yaml"]
    assert c["start_enabled"] is False and c["halt_disables"] is True and 0.0 < c["limit_fraction"] <= 0.5
    assert c["motion_bounds"] is True and c["sync"] is False and c["robot"] == "fr3"
    assert all(n.effective["use_sim_time"] is False for n in nodes)
    assert ("joint_command", "fr3_arm_controller/joint_trajectory") in by["controller"].remaps
    assert ("/joint_states", "franka/joint_states") in by["controller"].remaps
    assert by["recorder"].effective["source"] == "operator"
    assert dict(by["recorder"].remaps)["/joint_command"] == "fr3_arm_controller/joint_trajectory"
    _, nodes = resolve(ld, demonstrator="true", namespace="arm1", episodes="3")
    by = {n.executable: n for n in nodes}
    assert set(by) == {"controller", "recorder", "demonstrator"} and all(n.namespace == "arm1" for n in nodes)
    d = by["demonstrator"].effective
    assert d["source"] == "operator" and d["episodes"] == 3 and d["robot"] == "fr3"
    assert dict(by["demonstrator"].remaps)["/joint_states"] == "franka/joint_states"
    # the real file is the simulation's with other values: the same keys
    sim_keys = set(file_parameters(REPO / "config" / "controller.yaml", "controller"))
    assert set(file_parameters(REPO / "config" / "controller_real.yaml", "controller")) == sim_keys


def test_franka_jtc_parameters_fit_the_profile_and_the_controller() -> None:
    from cvmpc_ros.control.spec import load_controller_spec
    from cvmpc_ros.robot.config import load_robot_config

    p = file_parameters(REPO / "config" / "franka_jtc.yaml", "fr3_arm_controller")
    names = list(load_robot_config("fr3").joint_names)
    assert p["joints"] == names
    assert p["allow_nonzero_velocity_at_trajectory_end"] is False  # every message ends at rest
    assert p["interpolate_from_desired_state"] is True and p["interpolation_method"] == "splines"
    assert p["allow_partial_joints_goal"] is False and p["cmd_timeout"] == 0.0
    assert set(p["command_interfaces"]) <= {"position", "velocity", "acceleration", "effort"}
    assert set(p["state_interfaces"]) == {"position", "velocity"}
    assert p["speed_scaling.initial_scaling_factor"] == 1.0
    reanchor = max(load_controller_spec(n).rollout.reanchor_tolerance for n in ("mpc-friction", "cvmpc"))
    per_joint = {k.split(".")[1] for k in p if k.startswith("constraints.") and k.count(".") == 2}
    assert per_joint == set(names)
    for n in names:  # the path tolerance is a last resort beyond the controller's own re-anchoring
        assert p[f"constraints.{n}.trajectory"] >= 2 * reanchor and p[f"constraints.{n}.goal"] == 0.0


# ---------------------------------------------------------------- the executables, for real
def _help(executable: str) -> str:
    r = subprocess.run([*node_command(executable), "--help"], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert r.returncode == 0, r.stderr
    return r.stdout


def _arg(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return v if v else "''"
    return str(v)


def _topics(client: Any, name: str, ns: str) -> tuple[set[str], set[str]] | None:
    """(publisher topics, subscriber topics) of a remote node, None while discovery has not found it
    (rclpy raises NodeNameNonExistentError then)."""
    from rclpy._rclpy_pybind11 import NodeNameNonExistentError

    try:
        return ({t for t, _ in client.get_publisher_names_and_types_by_node(name, ns)},
                {t for t, _ in client.get_subscriber_names_and_types_by_node(name, ns)})
    except NodeNameNonExistentError:
        return None


def _settled_topics(client: Any, ex: Any, name: str, ns: str, what: str,
                    need_pubs: bool = True) -> tuple[set[str], set[str]]:
    """A remote node's topics once discovery shows it with subscriptions (and publishers) and two
    reads 0.3 s apart agree (its endpoints are announced one by one)."""
    import time

    seen: list[tuple[set[str], set[str]] | None] = [None]

    def settled() -> bool:
        now = _topics(client, name, ns)
        if now is None or not now[1] or (need_pubs and not now[0]):
            return False
        before, seen[0] = seen[0], now
        if before != now:
            t_end = time.monotonic() + 0.3
            while time.monotonic() < t_end:
                ex.spin_once(timeout_sec=0.05)
            return False
        return True

    spin_until(ex, settled, 20.0, what)
    assert seen[0] is not None
    return seen[0]


@pytest.fixture(scope="module")
def declared(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[list[DeclaredNode], dict[str, Any]]]:
    """The nodes of both launch files (the real one with the demonstrator), each distinct one started
    with its launch parameters and remaps; yields them and, per (namespace, name), what the running
    node reports: its declared names, the launched values, its topics."""
    mp = pytest.MonkeyPatch()
    try:
        _, sim = resolve(load_launch(LAUNCH / "sim.launch.py", mp))
        _, real = resolve(load_launch(LAUNCH / "real.launch.py", mp), demonstrator="true")
    finally:
        mp.undo()
    out = tmp_path_factory.mktemp("bags")
    nodes = [n for n in sim if n.executable == "sim_bridge"] + real  # the controller: the real launch's
    dom = domain_id()
    procs = {}
    for n in nodes:
        cmd = [*node_command(n.executable), "--ros-args"]
        for f in n.files:
            cmd += ["--params-file", str(f)]
        for k, v in n.overrides.items():
            cmd += ["-p", f"{k}:={_arg(out if k == 'output_dir' else v)}"]
        for a, b in n.remaps:
            cmd += ["-r", f"{a}:={b}"]
        procs[n.executable] = start_node(cmd, dom, REPO)
    reports: dict[str, Any] = {}
    try:
        from rcl_interfaces.srv import GetParameters, ListParameters

        with ros_client(dom, "test_launch_files") as (client, ex):
            for n in nodes:
                base = f"/{n.namespace}/{n.name}" if n.namespace else f"/{n.name}"
                lst = client.create_client(ListParameters, f"{base}/list_parameters")
                spin_until(ex, lst.service_is_ready, 120.0, f"{base}/list_parameters",
                           {k: p for k, p in procs.items() if k != "demonstrator"})
                fut = lst.call_async(ListParameters.Request())
                spin_until(ex, fut.done, 20.0, f"{base} parameter list")
                names = set(fut.result().result.names)
                get = client.create_client(GetParameters, f"{base}/get_parameters")
                keys = sorted(set(n.effective) & names)  # (an undeclared name has no value to get)
                fut = get.call_async(GetParameters.Request(names=keys))
                spin_until(ex, fut.done, 20.0, f"{base} parameter values")
                from rclpy.parameter import parameter_value_to_python

                got = {k: parameter_value_to_python(v) for k, v in zip(keys, fut.result().values, strict=True)}
                ns = f"/{n.namespace}" if n.namespace else "/"
                pubs, subs = _settled_topics(client, ex, n.name, ns, f"{base} in the graph")
                if n.executable == "controller":  # it takes the joint states on a reader node of its own
                    reader = f"{n.name}_state_reader"
                    subs |= _settled_topics(client, ex, reader, ns, f"{reader} in the graph", need_pubs=False)[1]
                reports[n.executable] = {"names": names, "values": got, "pubs": pubs, "subs": subs}
    finally:
        for name, p in procs.items():
            stop(p, name, tail=2000)
    yield nodes, reports


@pytest.mark.ros
def test_every_launched_parameter_is_declared_documented_and_set(
        declared: tuple[list[DeclaredNode], dict[str, Any]]) -> None:
    nodes, reports = declared
    for n in nodes:
        rep = reports[n.executable]
        keys = set(n.effective)
        missing = keys - rep["names"]
        assert not missing, f"{n.executable}: launched parameters it does not declare: {sorted(missing)}"
        text = _help(n.executable)
        undocumented = {k for k in keys - BUILTIN if k not in text}
        assert not undocumented, f"{n.executable}: launched parameters its --help does not name: {undocumented}"
        for k in keys:
            want, got = n.effective[k], rep["values"][k]
            if k == "output_dir":
                continue  # a temporary directory in this test
            if isinstance(want, list) and not want:
                continue  # an empty list is read as no value
            assert got == want, f"{n.executable}: {k} = {got!r}, launched {want!r}"
        for a, _b in n.remaps:  # a remap names a topic the node documents
            assert a in text, f"{n.executable}: remap of '{a}', which its --help does not name"


@pytest.mark.ros
def test_remapped_topics_are_the_arm_controllers(declared: tuple[list[DeclaredNode], dict[str, Any]]) -> None:
    _, reports = declared
    ctl, rec, demo = reports["controller"], reports["recorder"], reports["demonstrator"]
    assert "/fr3_arm_controller/joint_trajectory" in ctl["pubs"] and "/joint_command" not in ctl["pubs"]
    assert "/franka/joint_states" in ctl["subs"] and "/joint_states" not in ctl["subs"]
    assert {"/franka/joint_states", "/fr3_arm_controller/joint_trajectory"} <= rec["subs"]
    assert not any(t.startswith("/sim/") for t in rec["subs"])  # source: operator
    assert "/franka/joint_states" in demo["subs"]
    assert "/joint_states" in reports["sim_bridge"]["pubs"]
