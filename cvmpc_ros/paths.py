"""Where the package's data (``config/``) lives, on every install route.

Lookup order for the config directory:

1. ``$CVMPC_CONFIG_DIR`` if set;
2. the ament share directory ``share/cvmpc_ros/config`` (colcon install or a ROS install),
   found through ``ament_index_python`` when it is importable and knows the package;
3. ``<sys.prefix>/share/cvmpc_ros/config`` (a non-editable ``pip install``);
4. the source tree's ``config/`` next to this package (editable install, running from a clone).
"""

from __future__ import annotations

import os
import sys
from functools import lru_cache
from pathlib import Path

from cvmpc_ros.errors import NotFoundError

PACKAGE = "cvmpc_ros"


def _ament_share() -> Path | None:
    try:
        from ament_index_python.packages import (  # type: ignore[import-not-found,unused-ignore]
            PackageNotFoundError,
            get_package_share_directory,
        )
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(PACKAGE))
    except (PackageNotFoundError, ValueError, LookupError, OSError):
        return None


@lru_cache(maxsize=1)
def config_dir() -> Path:
    """The directory holding ``robots/panda.yaml``, ``objects/``, ``controllers/``, ..."""
    env = os.environ.get("CVMPC_CONFIG_DIR")
    candidates: list[Path] = []
    if env:
        candidates.append(Path(env))
    share = _ament_share()
    if share is not None:
        candidates.append(share / "config")
    candidates.append(Path(sys.prefix) / "share" / PACKAGE / "config")
    candidates.append(Path(__file__).resolve().parent.parent / "config")
    for c in candidates:
        if (c / "robots" / "panda.yaml").is_file():
            return c
    raise NotFoundError("config directory", " | ".join(str(c) for c in candidates))


def resolve_named(kind: str, subdir: str, name_or_path: str | os.PathLike[str]) -> Path:
    """Resolve ``name_or_path`` to a YAML file: an existing path, or ``config/<subdir>/<name>.yaml``.

    Raises:
        NotFoundError: listing the names that exist in ``config/<subdir>``.
    """
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.parent != Path("."):
        if p.is_file():
            return p
        raise NotFoundError(kind, str(p), available_names(subdir))
    candidate = config_dir() / subdir / f"{p.name}.yaml"
    if candidate.is_file():
        return candidate
    raise NotFoundError(kind, str(name_or_path), available_names(subdir))


def available_names(subdir: str) -> list[str]:
    """Names (file stems) of the YAML files in ``config/<subdir>``; a name starting with ``_`` is a
    shared part of the others (e.g. ``controllers/_base.yaml``), not one of them, and is left out."""
    try:
        d = config_dir() / subdir
    except NotFoundError:
        return []
    return sorted(f.stem for f in d.glob("*.yaml") if not f.stem.startswith("_"))
