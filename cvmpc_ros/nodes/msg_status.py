"""``/diagnostics`` and ``/sim/markers`` messages: what the nodes report about themselves and show
(no graph). Part of :mod:`cvmpc_ros.nodes.conversions`, which re-exports the public names (import
them from there).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from visualization_msgs.msg import Marker, MarkerArray

from cvmpc_ros.errors import InputError
from cvmpc_ros.nodes.msg_basics import finite_vector as _vec
from cvmpc_ros.nodes.msg_basics import header as _header
from cvmpc_ros.nodes.msg_basics import pose as _pose

# ---------------------------------------------------------------- diagnostics
_LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR,
           "stale": DiagnosticStatus.STALE}


def to_diagnostic_array(name: str, level: str, message: str, values: Mapping[str, object],
                        stamp: float | Time, hardware_id: str = "") -> DiagnosticArray:
    """One ``diagnostic_msgs/DiagnosticStatus`` in a ``DiagnosticArray``.

    ``level`` is 'ok', 'warn', 'error' or 'stale'; ``values`` become key/value strings (floats
    with 6 significant digits, sequences comma-separated).
    """
    if level not in _LEVELS:
        raise InputError(f"diagnostic level must be one of {sorted(_LEVELS)}, got '{level}'")

    def fmt(v: object) -> str:
        if isinstance(v, bool):
            return str(v).lower()
        if isinstance(v, float):
            return f"{v:.6g}"
        if isinstance(v, np.ndarray):
            v = v.tolist()
        if isinstance(v, list | tuple):
            return ", ".join(fmt(x) for x in v)
        return str(v)

    st = DiagnosticStatus(level=_LEVELS[level], name=name, message=message, hardware_id=hardware_id,
                          values=[KeyValue(key=str(k), value=fmt(v)) for k, v in values.items()])
    return DiagnosticArray(header=_header(stamp), status=[st])


def diagnostic_values(msg: DiagnosticArray | DiagnosticStatus, name: str | None = None) -> dict[str, str]:
    """The key/value pairs of a status (of the first one named ``name`` in an array; '' if none),
    plus 'message' and 'level' (0 OK, 1 WARN, 2 ERROR, 3 STALE) when the message does not use
    those keys."""
    if isinstance(msg, DiagnosticArray):
        found = [s for s in msg.status if name is None or s.name == name]
        if not found:
            return {}
        st = found[0]
    else:
        st = msg
    out = {kv.key: kv.value for kv in st.values}
    out.setdefault("message", st.message)
    lvl = st.level
    out.setdefault("level", str(int.from_bytes(lvl, "little") if isinstance(lvl, bytes) else int(lvl)))
    return out


# ---------------------------------------------------------------- MarkerArray
class MarkerSpec(NamedTuple):
    """One RViz marker: an id, a shape and its pose, extents and colour."""

    id: int
    shape: str  #: 'box', 'cylinder' or 'sphere'
    position: Sequence[float] | np.ndarray  #: (3,) [m] centre
    quat_wxyz: Sequence[float] | np.ndarray  #: (4,) orientation
    size: Sequence[float] | np.ndarray  #: (3,) [m] full extents (cylinder: 2r, 2r, height)
    rgba: Sequence[float]  #: (4,) colour, 0..1


_SHAPES = {"box": Marker.CUBE, "cylinder": Marker.CYLINDER, "sphere": Marker.SPHERE}


def to_marker_array(markers: Sequence[MarkerSpec], frame_id: str, stamp: float | Time, ns: str,
                    delete_ids: Sequence[int] = ()) -> MarkerArray:
    """Markers (ADD) plus DELETE entries for ``delete_ids`` -> ``visualization_msgs/MarkerArray``.

    Raises:
        InputError: an unknown shape, non-finite values, non-positive sizes or colours outside 0..1.
    """
    out = MarkerArray()
    header = _header(stamp, frame_id)
    for spec in markers:
        if spec.shape not in _SHAPES:
            raise InputError(f"marker {spec.id}: shape '{spec.shape}' is not one of {', '.join(_SHAPES)}")
        size = _vec(spec.size, 3, f"marker {spec.id} size")
        rgba = _vec(spec.rgba, 4, f"marker {spec.id} colour")
        if np.any(size <= 0.0):
            raise InputError(f"marker {spec.id}: sizes must be > 0, got {size.tolist()}")
        if np.any(rgba < 0.0) or np.any(rgba > 1.0):
            raise InputError(f"marker {spec.id}: colour components must be in 0..1, got {rgba.tolist()}")
        pose = _pose(spec.position, spec.quat_wxyz)
        m = Marker(header=header, ns=ns, id=int(spec.id), type=_SHAPES[spec.shape], action=Marker.ADD, pose=pose)
        m.scale.x, m.scale.y, m.scale.z = size.tolist()
        m.color.r, m.color.g, m.color.b, m.color.a = rgba.tolist()
        m.frame_locked = False
        out.markers.append(m)
    for i in delete_ids:
        out.markers.append(Marker(header=header, ns=ns, id=int(i), action=Marker.DELETE))
    return out
