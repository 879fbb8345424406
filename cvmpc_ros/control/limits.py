"""A fraction of the joint acceleration and jerk limits for the whole controller (the real arm's margin).

:func:`scale_limits` multiplies every acceleration and jerk fraction of a controller spec by one
factor ``limit_fraction`` in (0, 1]: the safety filter's (``safety.acceleration_fraction``,
``safety.jerk_fraction``, which also bound the MPC's sampled accelerations), the braking tail's
(``braking.*``) and the costs that assume a braking acceleration (``stop``, ``joint_limits``). So
every knot the controller sends — the filtered MPC knots, the plan, the braking tail — keeps
``limit_fraction`` times the limits the controller file allows. The velocity limits are left alone
(the robot profile's, and ``safety.velocity_fraction``).
"""

from __future__ import annotations

import dataclasses

from cvmpc_ros.control.spec import ControllerSpec
from cvmpc_ros.errors import ConfigError
from cvmpc_ros.yamlio import check_ranges


def scale_limits(spec: ControllerSpec, limit_fraction: float) -> ControllerSpec:
    """``spec`` with its acceleration and jerk fractions times ``limit_fraction`` (module docstring).

    Raises:
        ConfigError: ``limit_fraction`` not in (0, 1] (field ``limit_fraction``).
    """
    f = float(limit_fraction)
    if not 0.0 < f <= 1.0:
        raise ConfigError(f"must be in (0, 1] (a fraction of the limits), got {limit_fraction}",
                          field="limit_fraction")
    if f == 1.0:
        return spec
    sa, br, st, jl = spec.safety, spec.braking, spec.stop, spec.joint_limits
    out = dataclasses.replace(
        spec,
        safety=dataclasses.replace(sa, acceleration_fraction=sa.acceleration_fraction * f,
                                   jerk_fraction=sa.jerk_fraction * f),
        braking=dataclasses.replace(br, acceleration_fraction=br.acceleration_fraction * f,
                                    jerk_fraction=br.jerk_fraction * f),
        stop=dataclasses.replace(st, acceleration_fraction=st.acceleration_fraction * f),
        joint_limits=dataclasses.replace(jl, acceleration_fraction=jl.acceleration_fraction * f),
    )
    for name in ("safety", "braking", "stop", "joint_limits"):
        check_ranges(getattr(out, name), spec.source, f"{name}.")
    return out
