"""Objects carried on the tray, described by YAML files in ``config/objects/``.

A file gives ``shape`` (``box`` with full extents ``size: [x, y, z]``, or ``cylinder`` with
``radius`` and ``height``), ``mass`` [kg], ``mu`` (tray-object Coulomb friction) and an
optional ``com_offset`` [m] of the centre of mass from the geometric centre. The object frame
{B} used everywhere has its origin at the centre of the object's bottom face (the contact
surface), axes aligned with the tray frame when the object rests at its nominal pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cvmpc_ros.errors import ConfigError
from cvmpc_ros.paths import available_names, resolve_named
from cvmpc_ros.yamlio import Fields, load_yaml

SHAPES = ("box", "cylinder")


@dataclass(frozen=True)
class ObjectSpec:
    """A rigid object on the tray (frozen; built only by :func:`load_object` or directly)."""

    name: str
    shape: str  #: 'box' or 'cylinder'
    size: tuple[float, float, float]  #: [m] full extents (box); (2r, 2r, h) for a cylinder
    mass: float  #: [kg]
    mu: float  #: [-] Coulomb friction with the tray
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: [m] CoM - geometric centre
    source: Path | None = None

    @property
    def height(self) -> float:
        """[m] height of the object."""
        return self.size[2]

    @property
    def radius(self) -> float:
        """[m] cylinder radius (half the x extent for a box)."""
        return self.size[0] / 2.0

    @property
    def com(self) -> np.ndarray:
        """(3,) [m] centre of mass in the object frame {B} (origin at the bottom-face centre)."""
        return np.array([0.0, 0.0, self.height / 2.0]) + np.array(self.com_offset)

    def inertia(self) -> np.ndarray:
        """(3, 3) [kg m^2] inertia about the CoM, of the uniform solid of this shape and mass."""
        m = self.mass
        if self.shape == "box":
            x, y, z = self.size
            d = np.array([y * y + z * z, x * x + z * z, x * x + y * y]) * m / 12.0
        else:
            r, h = self.radius, self.height
            d = np.array([m * (3 * r * r + h * h) / 12.0] * 2 + [m * r * r / 2.0])
        return np.diag(d)

    def contact_points(self, inset: float = 0.0, n_rim: int = 8) -> np.ndarray:
        """(n, 3) [m] contact points on the footprint in {B}, shrunk towards the centre by ``inset``.

        A box gives its 4 bottom corners; a cylinder ``n_rim`` points on its bottom rim.
        """
        if self.shape == "box":
            hx = max(self.size[0] / 2.0 - inset, 1e-4)
            hy = max(self.size[1] / 2.0 - inset, 1e-4)
            return np.array([[sx * hx, sy * hy, 0.0] for sx in (1, -1) for sy in (1, -1)])
        r = max(self.radius - inset, 1e-4)
        ang = np.arange(n_rim) * 2.0 * math.pi / n_rim
        return np.stack([r * np.cos(ang), r * np.sin(ang), np.zeros(n_rim)], axis=1)

    def with_properties(self, *, mass: float | None = None, mu: float | None = None,
                        com_offset: tuple[float, float, float] | None = None) -> ObjectSpec:
        """A copy with some nominal properties replaced (a biased demonstrator's belief)."""
        return ObjectSpec(
            name=self.name,
            shape=self.shape,
            size=self.size,
            mass=self.mass if mass is None else check_positive(mass, "mass"),
            mu=self.mu if mu is None else check_positive(mu, "mu"),
            com_offset=self.com_offset if com_offset is None else com_offset,
            source=self.source,
        )


def check_positive(v: float, name: str) -> float:
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"must be a finite number > 0, got {v}", field=name)
    return float(v)


def object_names() -> list[str]:
    """Names of the shipped objects (``config/objects/*.yaml``)."""
    return available_names("objects")


def load_object(name_or_path: str | Path) -> ObjectSpec:
    """Load an object by shipped name (``cube``) or YAML path.

    Raises:
        NotFoundError: unknown name or missing file (lists the shipped names).
        ConfigError: naming the field and the file (negative mass, unknown shape, mu <= 0, a
            missing field, ...).
    """
    path = resolve_named("object", "objects", name_or_path)
    f = Fields(load_yaml(path), path)
    shape = f.str("shape", choices=SHAPES)
    if shape == "box":
        sx, sy, sz = f.floats("size", length=3, gt=0.0)
        size = (sx, sy, sz)
    else:
        r = f.float("radius", gt=0.0)
        h = f.float("height", gt=0.0)
        size = (2 * r, 2 * r, h)
    mass = f.float("mass", gt=0.0)
    mu = f.float("mu", gt=0.0)
    off = f.floats("com_offset", (0.0, 0.0, 0.0), length=3)
    for i, (o, s) in enumerate(zip(off, size, strict=True)):
        if abs(o) >= s / 2.0:
            raise ConfigError(
                f"CoM offset {o} m lies outside the object (half extent {s / 2.0} m)",
                path=path,
                field=f"com_offset[{i}]",
            )
    name = f.str("name", path.stem)
    return ObjectSpec(name=name, shape=shape, size=size, mass=mass, mu=mu,
                      com_offset=(off[0], off[1], off[2]), source=path)
