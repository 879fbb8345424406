"""Rotation matrix <-> unit quaternion (w, x, y, z: the MuJoCo / core convention), numpy only."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from cvmpc_ros.errors import InputError


def rotation_to_quat_wxyz(R: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix -> (4,) unit quaternion w-x-y-z with w >= 0 (Shepperd's method).

    Raises:
        InputError: not a finite (3, 3) array.
    """
    m = np.asarray(R, dtype=np.float64)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise InputError(f"rotation matrix: expected a finite (3, 3) array, got shape {m.shape}")
    tr = float(np.trace(m))
    i = int(np.argmax([tr, m[0, 0], m[1, 1], m[2, 2]]))
    if i == 0:
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    else:
        a = i - 1
        b, c = (a + 1) % 3, (a + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + m[a, a] - m[b, b] - m[c, c], 0.0))
        q = np.empty(4)
        q[0] = (m[c, b] - m[b, c]) / s
        q[1 + a] = 0.25 * s
        q[1 + b] = (m[a, b] + m[b, a]) / s
        q[1 + c] = (m[a, c] + m[c, a]) / s
    q /= np.linalg.norm(q)
    return -q if q[0] < 0.0 else q


def quat_wxyz_to_rotation(qw: float, qx: float, qy: float, qz: float) -> np.ndarray:
    """Quaternion w, x, y, z (normalised here) -> (3, 3) rotation matrix."""
    q = np.array([qw, qx, qy, qz], dtype=np.float64)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
