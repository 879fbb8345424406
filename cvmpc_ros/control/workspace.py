"""The goal workspace box (``config/workspace.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cvmpc_ros.errors import ConfigError, InputError
from cvmpc_ros.paths import config_dir
from cvmpc_ros.yamlio import Fields, load_yaml


@dataclass(frozen=True)
class Workspace:
    lower: tuple[float, float, float]  #: [m] world frame
    upper: tuple[float, float, float]  #: [m]
    min_distance: float = 0.25  #: [m] sampled goals are at least this far from the start
    left_start_goal_y_max: float = 0.0  #: [m] goals for the 'left' start lie at y below this

    def contains(self, p: np.ndarray) -> bool:
        p = np.asarray(p, dtype=np.float64)
        return bool(np.all(p >= np.array(self.lower)) and np.all(p <= np.array(self.upper)))

    def check(self, goal: np.ndarray) -> np.ndarray:
        """The goal as a (3,) float64 array, or InputError naming what is wrong with it."""
        g = np.asarray(goal, dtype=np.float64).reshape(-1)
        if g.shape != (3,):
            raise InputError(f"goal must be 3 numbers [x, y, z] in m, got {g.tolist()}")
        if not np.all(np.isfinite(g)):
            raise InputError(f"goal is not finite: {g.tolist()}")
        if not self.contains(g):
            raise InputError(f"goal {np.round(g, 3).tolist()} m is outside the workspace box "
                             f"{list(self.lower)} .. {list(self.upper)}")
        return g

    def sample(self, rng: np.random.Generator, start: np.ndarray, start_name: str = "center") -> np.ndarray:
        """A uniform goal in the box at least ``min_distance`` from ``start`` (right half for 'left')."""
        lo, hi = np.array(self.lower), np.array(self.upper)
        if start_name == "left":
            hi = hi.copy()
            hi[1] = min(hi[1], self.left_start_goal_y_max)
        for _ in range(10_000):
            g = rng.uniform(lo, hi)
            if np.linalg.norm(g - start) >= self.min_distance:
                return g
        raise InputError(f"no goal in the workspace is {self.min_distance} m from the start {start.tolist()}")


def load_workspace(path: str | Path | None = None) -> Workspace:
    p = Path(path) if path is not None else config_dir() / "workspace.yaml"
    f = Fields(load_yaml(p), p)
    w = f.sub("workspace")
    lo = w.floats("lower", length=3)
    hi = w.floats("upper", length=3)
    if not all(a < b for a, b in zip(lo, hi, strict=True)):
        raise ConfigError(f"lower {lo} must be below upper {hi}", path=p, field="workspace.lower")
    return Workspace(lower=(lo[0], lo[1], lo[2]), upper=(hi[0], hi[1], hi[2]),
                     min_distance=w.float("min_distance", 0.25, ge=0.0),
                     left_start_goal_y_max=f.float("left_start_goal_y_max", 0.0))
