"""The object library (config/objects) and the config errors of objects and the robot config."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from cvmpc_ros.errors import ConfigError, NotFoundError
from cvmpc_ros.objects import load_object, object_names
from cvmpc_ros.paths import config_dir
from cvmpc_ros.robot.config import load_panda_config

GOOD = {"name": "probe", "shape": "box", "size": [0.05, 0.05, 0.05], "mass": 0.05, "mu": 0.3}


def test_library_has_enough_objects() -> None:
    names = object_names()
    assert len(names) >= 10, f"expected >= 10 shipped objects, got {len(names)}: {names}"
    assert {"cube", "cube_real"} <= set(names), f"cube/cube_real missing from {names}"


@pytest.mark.parametrize("name", object_names())
def test_every_shipped_object_loads(name: str) -> None:
    obj = load_object(name)
    text = (config_dir() / "objects" / f"{name}.yaml").read_text()
    assert text.lstrip().startswith("#"), f"{name}.yaml has no leading comment"
    assert obj.name == name, f"{name}.yaml declares name {obj.name!r}"
    assert 0.03 <= obj.mass <= 0.3, f"{name}: mass {obj.mass} kg outside [0.03, 0.3]"
    assert obj.mu > 0 and all(s > 0 for s in obj.size), f"{name}: mu {obj.mu}, size {obj.size}"
    com = obj.com
    assert 0 < com[2] < obj.height, f"{name}: CoM height {com[2]} m outside (0, {obj.height})"


def test_library_has_tall_objects_that_tip_before_sliding() -> None:
    tippers = []
    for n in object_names():
        o = load_object(n)
        if (o.size[0] / 2.0) / o.com[2] < o.mu:
            tippers.append(n)
    assert len(tippers) >= 2, f"expected >= 2 objects with half width / CoM height < mu, got {tippers}"


def test_cube_numbers_unchanged() -> None:
    c, r = load_object("cube"), load_object("cube_real")
    assert (c.size, c.mass, c.mu) == ((0.05, 0.05, 0.05), 0.05, 0.3), f"cube: {c}"
    assert (r.size, r.mass, r.mu) == ((0.05, 0.05, 0.05), 0.06, 0.3), f"cube_real: {r}"


def _write(tmp_path: Path, data: dict[str, object]) -> Path:
    p = tmp_path / "bad_object.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"mass": -0.1}, "mass"),
        ({"mass": 0.0}, "mass"),
        ({"shape": "sphere"}, "shape"),
        ({"mu": 0.0}, "mu"),
        ({"mu": -0.3}, "mu"),
        ({"mass": None}, "mass"),  # a missing field
        ({"size": [0.05, 0.05]}, "size"),
        ({"com_offset": [0.0, 0.0, 0.03]}, "com_offset[2]"),
    ],
)
def test_bad_object_yaml_names_field_and_file(tmp_path: Path, change: dict[str, object], field: str) -> None:
    data = {**GOOD, **change}
    data = {k: v for k, v in data.items() if v is not None}
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError) as info:
        load_object(path)
    err = info.value
    assert err.field == field, f"{change}: error names field {err.field!r}, expected {field!r}: {err}"
    assert err.path == path, f"{change}: error names file {err.path}, expected {path}: {err}"
    assert field in str(err) and str(path) in str(err), f"message lacks field/file: {err}"


def test_cylinder_missing_radius(tmp_path: Path) -> None:
    path = _write(tmp_path, {"shape": "cylinder", "height": 0.1, "mass": 0.1, "mu": 0.3})
    with pytest.raises(ConfigError) as info:
        load_object(path)
    assert info.value.field == "radius" and info.value.path == path, f"{info.value}"


def test_unknown_object_name_lists_names() -> None:
    with pytest.raises(NotFoundError) as info:
        load_object("no_such_object")
    err = info.value
    assert "cube" in err.available and "can" in err.available, f"available: {err.available}"
    assert "cube" in str(err) and "no_such_object" in str(err), f"message: {err}"


def test_missing_object_file_is_not_found(tmp_path: Path) -> None:
    with pytest.raises(NotFoundError):
        load_object(tmp_path / "nope.yaml")


def test_panda_config_with_missing_urdf(tmp_path: Path) -> None:
    data = yaml.safe_load((config_dir() / "robots" / "panda.yaml").read_text())
    data["robot"]["urdf"] = str(tmp_path / "does_not_exist.urdf")
    path = tmp_path / "panda.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as info:
        load_panda_config(path)
    err = info.value
    assert err.field == "robot.urdf", f"field {err.field!r}: {err}"
    assert err.path == path and "does_not_exist.urdf" in str(err), f"{err}"
