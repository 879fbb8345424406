"""Reading YAML config files into typed values, with errors that name the field and the file.

A config dataclass declares each numeric field's physical range next to the field with
:func:`ranged`; :func:`dataclass_from_mapping` checks it when it fills the dataclass from a file,
and :func:`check_ranges` checks an instance (e.g. after an override from the command line)::

    @dataclass(frozen=True)
    class GoalCostConfig:
        weight: float = ranged(100.0, ge=0.0)  #: [1/m] a weight is never negative
        level_radius: float = ranged(0.1, gt=0.0)  #: [m] divides: 0 is not a radius
        fraction: float = ranged(0.5, gt=0.0, le=1.0)  #: [-] of a limit: (0, 1]
        mu: float | None = ranged(None, gt=0.0)  #: None (no value) is not checked

The bounds are ``gt`` / ``ge`` (lower, open / closed) and ``lt`` / ``le`` (upper); the default
itself must lie in the range (checked when the class is defined).
"""

from __future__ import annotations

import builtins
import dataclasses
import math
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import yaml

from cvmpc_ros.errors import ConfigError

T = TypeVar("T")

#: the key of a field's :class:`Range` in its ``dataclasses.field`` metadata
RANGE = "cvmpc_range"


@dataclasses.dataclass(frozen=True)
class Range:
    """An interval of the numbers: lower bound ``gt`` (open) or ``ge`` (closed), upper ``lt`` / ``le``."""

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None

    def __post_init__(self) -> None:
        if self.gt is not None and self.ge is not None:
            raise ValueError("a range has one lower bound: gt or ge")
        if self.lt is not None and self.le is not None:
            raise ValueError("a range has one upper bound: lt or le")

    def __contains__(self, v: float) -> builtins.bool:
        return ((self.gt is None or v > self.gt) and (self.ge is None or v >= self.ge)
                and (self.lt is None or v < self.lt) and (self.le is None or v <= self.le))

    def __str__(self) -> builtins.str:
        lo = f"({self.gt:g}" if self.gt is not None else f"[{self.ge:g}" if self.ge is not None else None
        hi = f"{self.lt:g})" if self.lt is not None else f"{self.le:g}]" if self.le is not None else None
        if lo is not None and hi is not None:
            return f"in {lo}, {hi}"
        if lo is not None:
            return f"{'>' if self.gt is not None else '>='} {lo[1:]}"
        if hi is not None:
            return f"{'<' if self.lt is not None else '<='} {hi[:-1]}"
        return "any number"


def ranged(default: T, *, gt: float | None = None, ge: float | None = None, lt: float | None = None,
           le: float | None = None) -> T:
    """A dataclass field holding a number in a range (see the module docstring).

    ``default`` None (an optional number) is allowed and never checked; a default outside the
    range is a ValueError when the class is defined.
    """
    r = Range(gt=gt, ge=ge, lt=lt, le=le)
    if default is not None and not (isinstance(default, (int, float)) and default in r):
        raise ValueError(f"default {default!r} is not {r}")
    return dataclasses.field(default=default, metadata={RANGE: r})  # type: ignore[no-any-return]


def field_range(cls: type, name: str) -> Range | None:
    """The :class:`Range` declared for field ``name`` of dataclass ``cls`` (None: none declared)."""
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if f.name == name:
            r = f.metadata.get(RANGE)
            return r if isinstance(r, Range) else None
    raise KeyError(name)


def check_ranges(cfg: Any, path: str | Path | None = None, prefix: str = "") -> None:
    """Check every ranged field of the dataclass instance ``cfg``; a value outside its range is a
    ConfigError naming ``prefix + field`` and ``path``."""
    for f in dataclasses.fields(cfg):
        r = f.metadata.get(RANGE)
        v = getattr(cfg, f.name)
        if not isinstance(r, Range) or v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"expected a number, got {v!r}", path=path, field=prefix + f.name)
        if not math.isfinite(v):
            raise ConfigError(f"must be finite, got {v}", path=path, field=prefix + f.name)
        if v not in r:
            raise ConfigError(f"must be {r}, got {v}", path=path, field=prefix + f.name)


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Load a YAML mapping; a missing file, a parse error or a non-mapping is a ConfigError."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError("file does not exist", path=p)
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"not valid YAML: {exc}", path=p) from exc
    if not isinstance(data, dict):
        raise ConfigError("expected a mapping at the top level", path=p)
    return data


class Fields:
    """Typed access to a mapping read from ``path``; every error names ``prefix.key`` and the file."""

    def __init__(self, data: Mapping[str, Any], path: builtins.str | Path | None, prefix: builtins.str = ""):
        self.data = data
        self.path = path
        self.prefix = prefix

    def _name(self, key: builtins.str) -> builtins.str:
        return f"{self.prefix}{key}"

    def has(self, key: builtins.str) -> builtins.bool:
        return key in self.data and self.data[key] is not None

    def raw(self, key: builtins.str, default: Any = ...) -> Any:
        if key not in self.data or self.data[key] is None:
            if default is ...:
                raise ConfigError("missing required field", path=self.path, field=self._name(key))
            return default
        return self.data[key]

    def sub(self, key: builtins.str, default: Mapping[str, Any] | None = None) -> Fields:
        v = self.raw(key, default if default is not None else ...)
        if not isinstance(v, Mapping):
            raise ConfigError("expected a mapping", path=self.path, field=self._name(key))
        return Fields(v, self.path, self._name(key) + ".")

    def str(self, key: builtins.str, default: Any = ..., choices: Sequence[str] | None = None) -> builtins.str:
        v = self.raw(key, default)
        if not isinstance(v, builtins.str):
            raise ConfigError(f"expected a string, got {v!r}", path=self.path, field=self._name(key))
        if choices is not None and v not in choices:
            raise ConfigError(
                f"'{v}' is not one of {', '.join(choices)}", path=self.path, field=self._name(key)
            )
        return v

    def float(
        self,
        key: builtins.str,
        default: Any = ...,
        *,
        gt: builtins.float | None = None,
        ge: builtins.float | None = None,
        le: builtins.float | None = None,
    ) -> builtins.float:
        v = self.raw(key, default)
        return check_float(v, self._name(key), self.path, gt=gt, ge=ge, le=le)

    def int(self, key: builtins.str, default: Any = ..., *, ge: builtins.int | None = None) -> builtins.int:
        v = self.raw(key, default)
        if isinstance(v, builtins.bool) or not isinstance(v, builtins.int):
            raise ConfigError(f"expected an integer, got {v!r}", path=self.path, field=self._name(key))
        if ge is not None and v < ge:
            raise ConfigError(f"must be >= {ge}, got {v}", path=self.path, field=self._name(key))
        return v

    def bool(self, key: builtins.str, default: Any = ...) -> builtins.bool:
        v = self.raw(key, default)
        if not isinstance(v, builtins.bool):
            raise ConfigError(f"expected true/false, got {v!r}", path=self.path, field=self._name(key))
        return v

    def floats(
        self,
        key: builtins.str,
        default: Any = ...,
        *,
        length: builtins.int | None = None,
        gt: builtins.float | None = None,
    ) -> tuple[builtins.float, ...]:
        v = self.raw(key, default)
        if isinstance(v, (str, bytes)) or not isinstance(v, Sequence):
            raise ConfigError(f"expected a list of numbers, got {v!r}", path=self.path, field=self._name(key))
        if length is not None and len(v) != length:
            raise ConfigError(
                f"expected {length} numbers, got {len(v)}", path=self.path, field=self._name(key)
            )
        return tuple(
            check_float(x, f"{self._name(key)}[{i}]", self.path, gt=gt) for i, x in enumerate(v)
        )


def check_float(
    v: Any,
    name: str,
    path: str | Path | None,
    *,
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
) -> float:
    """``v`` as a finite float within the bounds, else a ConfigError naming ``name``."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"expected a number, got {v!r}", path=path, field=name)
    f = float(v)
    if not math.isfinite(f):
        raise ConfigError(f"must be finite, got {f}", path=path, field=name)
    if gt is not None and not f > gt:
        raise ConfigError(f"must be > {gt}, got {f}", path=path, field=name)
    if ge is not None and not f >= ge:
        raise ConfigError(f"must be >= {ge}, got {f}", path=path, field=name)
    if le is not None and not f <= le:
        raise ConfigError(f"must be <= {le}, got {f}", path=path, field=name)
    return f


def dataclass_from_mapping(cls: type[T], data: Mapping[str, Any] | None, path: str | Path | None,
                           prefix: str = "") -> T:
    """Fill the frozen dataclass ``cls`` from ``data``; absent fields keep their defaults.

    Supports float, int, bool, str and tuple[float, ...] fields. Unknown keys, ill-typed values
    and numbers outside their field's :func:`ranged` range are ConfigErrors naming
    ``prefix + key`` and ``path``.
    """
    hints = typing.get_type_hints(cls)
    data = data or {}
    if not isinstance(data, Mapping):
        raise ConfigError("expected a mapping", path=path, field=prefix.rstrip(".") or None)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for key in data:
        if key not in names:
            raise ConfigError(f"unknown field; known: {', '.join(sorted(names))}", path=path,
                              field=f"{prefix}{key}")
    f = Fields(data, path, prefix)
    kw: dict[str, Any] = {}
    for key in data:
        hint = hints[key]
        args = typing.get_args(hint)
        if type(None) in args and len(args) == 2:  # Optional[X]
            if data[key] is None:
                kw[key] = None
                continue
            hint = next(a for a in args if a is not type(None))
        if hint is float:
            kw[key] = f.float(key)
        elif hint is bool:
            kw[key] = f.bool(key)
        elif hint is int:
            kw[key] = f.int(key)
        elif hint is str:
            kw[key] = f.str(key)
        elif typing.get_origin(hint) is tuple:
            kw[key] = f.floats(key)
        else:
            kw[key] = f.raw(key)
    try:
        cfg = cls(**kw)
    except (TypeError, ValueError) as exc:
        raise ConfigError(str(exc), path=path, field=prefix.rstrip(".") or None) from exc
    check_ranges(cfg, path, prefix)
    return cfg
