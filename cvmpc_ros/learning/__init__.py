"""Offline learning (ROS-free): tray observations, labelled transitions, the value ensemble,
Bellman training (paper Eq. 1) and model files.

- :mod:`~cvmpc_ros.learning.observations` — the 24-number tray state and the observation sets.
- :mod:`~cvmpc_ros.learning.dataset` — ``(x, c, x', done)`` transitions, labelling, ``.npz`` files.
- :mod:`~cvmpc_ros.learning.ensemble` — K MLPs as one batched network; fast chunked inference.
- :mod:`~cvmpc_ros.learning.training` — value / one-step cost training, ``TrainConfig``.
- :mod:`~cvmpc_ros.learning.model_io` — ``model.safetensors`` + ``model.json``, verified loading.
"""

from cvmpc_ros.learning.dataset import (
    DatasetError,
    EpisodeTransitions,
    TransitionDataset,
    concatenate,
    transitions_from_episode,
)
from cvmpc_ros.learning.ensemble import ValueEnsemble, ensemble_gflops
from cvmpc_ros.learning.model_io import LoadedModel, ModelError, load_model, save_model
from cvmpc_ros.learning.observations import OBS_SETS, STATE_DIM, obs_dim, observe, state_from_tray
from cvmpc_ros.learning.training import TrainConfig, TrainResult, load_train_config, train_value_ensemble

__all__ = [
    "OBS_SETS",
    "STATE_DIM",
    "DatasetError",
    "EpisodeTransitions",
    "LoadedModel",
    "ModelError",
    "TrainConfig",
    "TrainResult",
    "TransitionDataset",
    "ValueEnsemble",
    "concatenate",
    "ensemble_gflops",
    "load_model",
    "load_train_config",
    "obs_dim",
    "observe",
    "save_model",
    "state_from_tray",
    "train_value_ensemble",
    "transitions_from_episode",
]
