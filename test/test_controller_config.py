"""Controller configuration that means what it says: ranges checked at load, a base file, cost terms
on when present."""

from __future__ import annotations

import dataclasses
import re
import typing
from dataclasses import dataclass
from pathlib import Path

import pytest

from cvmpc_ros.control.controller import WaiterController
from cvmpc_ros.control.costs.posture import PostureCostConfig
from cvmpc_ros.control.costs.tray_motion import OrientationCostConfig
from cvmpc_ros.control.spec import ControllerSpec, controller_names, load_controller_spec, spec_sections
from cvmpc_ros.control.workspace import load_workspace
from cvmpc_ros.errors import ConfigError
from cvmpc_ros.yamlio import check_ranges, dataclass_from_mapping, field_range, ranged


@dataclass(frozen=True)
class _Example:
    dt: float = ranged(0.02, gt=0.0)
    fraction: float = ranged(0.5, gt=0.0, le=1.0)
    count: int = ranged(3, ge=1)
    mu: float | None = ranged(None, gt=0.0)
    name: str = ""


def test_ranged_fields_are_checked_by_dataclass_from_mapping(tmp_path: Path) -> None:
    p = tmp_path / "x.yaml"
    assert dataclass_from_mapping(_Example, {"dt": 0.1, "count": 2, "mu": 0.3}, p) == _Example(0.1, 0.5, 2, 0.3)
    cases = [({"dt": 0.0}, "dt", r"must be > 0, got 0.0"), ({"fraction": 1.5}, "fraction", r"in \(0, 1\]"),
             ({"count": 0}, "count", ">= 1"), ({"mu": -1.0}, "mu", "> 0"), ({"dt": "fast"}, "dt", "a number")]
    for data, field, msg in cases:
        with pytest.raises(ConfigError, match=msg) as err:
            dataclass_from_mapping(_Example, data, p, "sec.")
        assert err.value.field == f"sec.{field}" and err.value.path == p
    assert str(field_range(_Example, "fraction")) == "in (0, 1]" and field_range(_Example, "name") is None
    with pytest.raises(ConfigError, match=r"sec\.count"):
        check_ranges(_Example(count=-2), p, "sec.")
    with pytest.raises(ValueError, match="default 0 is not >= 1"):
        ranged(0, ge=1)


# --- controller files -----------------------------------------------------------------------------

def _load(tmp_path: Path, text: str, name: str = "c.yaml") -> ControllerSpec:
    p = tmp_path / name
    p.write_text(text)
    return load_controller_spec(p)


def _error(tmp_path: Path, text: str, name: str = "c.yaml") -> ConfigError:
    with pytest.raises(ConfigError) as err:
        _load(tmp_path, text, name)
    assert err.value.path is not None and str(err.value.path) in str(err.value)
    assert err.value.field is not None and f"'{err.value.field}'" in str(err.value)
    return err.value


@pytest.mark.parametrize(("text", "field", "message"), [
    ("rollout: {dt: -0.02}", "rollout.dt", r"must be > 0, got -0.02"),  # below the range
    ("safety: {velocity_fraction: 1.2}", "safety.velocity_fraction", r"must be in \(0, 1\], got 1.2"),  # above
    ("stop: {weight: heavy}", "stop.weight", "expected a number, got 'heavy'"),  # wrong type
    ("value_ensemble: {members: 2.5}", "value_ensemble.members", "expected an integer"),  # wrong type
    ("goal: {level_radius: 0}", "goal.level_radius", r"must be > 0, got 0.0"),  # open bound, at it
    ("safety: {dt: 0}", "safety.dt", r"must be > 0, got 0.0"),  # open bound, at it
    ("friction_model: {mu_margin: 1.0}", "friction_model.mu_margin", r"in \[0, 1\), got 1.0"),  # open upper
    ("posture: {wieght: 1.0}", "posture.wieght", "unknown field; known: weight"),  # unknown field
    ("postur: {weight: 1.0}", "postur", "unknown section"),
    ("orientation: {weight: .nan}", "orientation.weight", "must be finite"),
    ("rollout: {dt: 0.02, dt_max: 0.01}", "rollout.dt_max", "the steps grow"),  # cross-field
    ("safety: {dt: 0.01}", "safety.dt", "must equal rollout.dt"),
    ("mppi: {init_std: 0.01, min_std: 0.05}", "mppi.min_std", "must be <= init_std"),
    ("rolling: {commit_periods: 1}", "rolling.commit_periods", ">= 2"),
    ("goal: {enabled: false}", "goal.enabled", "always on"),
    ("posture: {enabled: 'no'}", "posture.enabled", "expected true/false"),
    ("posture:", "posture", "expected a mapping"),
])
def test_a_bad_value_names_its_field_and_file(tmp_path: Path, text: str, field: str, message: str) -> None:
    err = _error(tmp_path, text + "\n")
    assert err.field == field and err.path == tmp_path / "c.yaml"
    assert re.search(message, err.message), err.message


def test_bases_merge_and_errors_name_the_file_of_the_value(tmp_path: Path) -> None:
    base = tmp_path / "b.yaml"
    base.write_text("goal: {weight: 50.0, level_radius: 0.0}\nposture: {weight: 0.5}\n")
    # the bad value is the base's: the error names the base file, not the controller
    err = _error(tmp_path, "base: b.yaml\nstop: {weight: 3.0}\n")
    assert err.field == "goal.level_radius" and err.path == base
    # the controller's value replaces the base's, key by key
    spec = _load(tmp_path, "base: b.yaml\ngoal: {level_radius: 0.2}\n")
    assert spec.goal.weight == 50.0 and spec.goal.level_radius == 0.2 and spec.posture.weight == 0.5  # type: ignore[union-attr]
    err = _error(tmp_path, "base: b.yaml\ngoal: {level_radius: -1}\n")
    assert err.field == "goal.level_radius" and err.path == tmp_path / "c.yaml"
    # a bare name is a file of config/controllers: the shipped base alone is mpc-goal
    spec = _load(tmp_path, "description: mine\nbase: _base\n")
    goal = load_controller_spec("mpc-goal")
    assert dataclasses.replace(spec, name="mpc-goal", description=goal.description, source=goal.source) == goal
    assert "_base" not in controller_names()
    assert _error(tmp_path, "base: nope.yaml\n").field == "base"
    (tmp_path / "x.yaml").write_text("base: y.yaml\n")
    (tmp_path / "y.yaml").write_text("base: x.yaml\n")
    with pytest.raises(ConfigError, match="cycle"):
        load_controller_spec(tmp_path / "x.yaml")


def test_a_term_is_on_when_present_unless_enabled_false(tmp_path: Path, panda) -> None:  # type: ignore[no-untyped-def]
    assert _load(tmp_path, "orientation: {weight: 3.0}\n").orientation == OrientationCostConfig(weight=3.0)
    assert _load(tmp_path, "posture: {}\n", "d.yaml").manipulability is None  # absent: off
    spec = _load(tmp_path, "base: mpc-friction\nfriction_cone: {enabled: false}\ntray_velocity: {enabled: false}\n")
    assert spec.friction_cone is None and spec.tray_velocity is None and spec.posture is not None
    names = [c.name for c in WaiterController(spec, panda, None, load_workspace()).rollout.costs]
    assert names == ["goal", "joint_limits", "stop", "manipulability", "posture"]
    # a disabled term's values are still checked; enabled: true turns it back on
    assert _error(tmp_path, "posture: {enabled: false, weight: -1}\n").field == "posture.weight"
    (tmp_path / "off.yaml").write_text("posture: {enabled: false, weight: 2.0}\n")
    assert _load(tmp_path, "base: off.yaml\nposture: {enabled: true}\n").posture == PostureCostConfig(weight=2.0)


def test_a_term_with_all_weights_zero_is_an_error(tmp_path: Path) -> None:
    err = _error(tmp_path, "base: _base\ntray_velocity: {limit_weight: 0}\n")
    assert err.field == "tray_velocity" and err.path == tmp_path / "c.yaml"
    assert "all weights are 0 (weight, limit_weight)" in err.message and "use enabled: false" in err.message
    assert "enabled: false" in _error(tmp_path, "orientation: {}\n").message  # the default weight is 0
    assert "always on" in _error(tmp_path, "stop: {weight: 0}\n").message
    assert _error(tmp_path, "value_ensemble: {weight: 0}\n").field == "value_ensemble"


def test_every_numeric_field_of_a_controller_spec_has_a_range() -> None:
    for section, (cls, _optional) in spec_sections().items():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            kinds = set(typing.get_args(hints[f.name])) | {hints[f.name]}
            if kinds & {int, float}:
                assert field_range(cls, f.name) is not None, f"{section}.{f.name} has no range"
