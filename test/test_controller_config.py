"""Controller configuration that means what it says: ranges checked at load, a base file, cost terms
on when present."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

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
