"""Typed errors of cvmpc_ros, all derived from :class:`CvmpcError`.

CLIs catch :class:`CvmpcError` and print its message (no traceback): every error a user can
cause by bad input is one of these, and its message names what was wrong and where.
"""

from __future__ import annotations

from pathlib import Path


class CvmpcError(Exception):
    """Base class of every error raised on purpose by cvmpc_ros."""


class ConfigError(CvmpcError):
    """A configuration file or value is invalid.

    Attributes:
        message: what is wrong, without the field and the file.
        path: the file the value came from (None for values given in code).
        field: dotted name of the offending field (None when the whole file is wrong).
    """

    def __init__(self, message: str, *, path: str | Path | None = None, field: str | None = None):
        self.message = message
        self.path = None if path is None else Path(path)
        self.field = field
        where = []
        if field is not None:
            where.append(f"field '{field}'")
        if path is not None:
            where.append(f"in {path}")
        super().__init__(f"{message} ({', '.join(where)})" if where else message)


class NotFoundError(CvmpcError):
    """A named resource (object, controller, model, URDF, ...) does not exist.

    Attributes:
        kind: what was looked up ("object", "controller", "urdf", ...).
        name: the name or path that was asked for.
        available: the names that do exist, when they can be listed.
    """

    def __init__(self, kind: str, name: str, available: list[str] | None = None):
        self.kind = kind
        self.name = name
        self.available = list(available or [])
        msg = f"unknown {kind} '{name}'"
        if self.available:
            msg += f"; available: {', '.join(sorted(self.available))}"
        super().__init__(msg)


class InputError(CvmpcError):
    """A runtime input (state, goal, command) is invalid: non-finite, wrong shape, out of range."""
