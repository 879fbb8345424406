"""Generic sampling MPC (STORM-style MPPI); knows nothing about robots or value functions."""

from cvmpc_ros.mpc.optimizer import MPPI, BoundedRollout, MPPIConfig, Rollout
from cvmpc_ros.mpc.sampling import FilteredGaussianNoise, HaltonBSplineNoise, NoiseSampler

__all__ = [
    "MPPI",
    "BoundedRollout",
    "FilteredGaussianNoise",
    "HaltonBSplineNoise",
    "MPPIConfig",
    "NoiseSampler",
    "Rollout",
]
