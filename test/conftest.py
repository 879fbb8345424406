"""Shared fixtures: seeds, torch device/threads, the robot model (built once per session)."""

from __future__ import annotations

import os
import random

import numpy as np
import pytest
import torch

#: The seed every test starts from (tests that need several draw from ``rng``).
SEED = 1234


def pytest_configure(config: pytest.Config) -> None:
    # Two cores on the CI machine: keep torch from oversubscribing when MuJoCo runs beside it.
    torch.set_num_threads(int(os.environ.get("CVMPC_TEST_THREADS", "1")))


@pytest.fixture(autouse=True)
def _seed_everything() -> None:
    random.seed(SEED)
    np.random.seed(SEED)  # noqa: NPY002 - legacy global RNG of third-party code
    torch.manual_seed(SEED)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(SEED)


def _devices() -> list[str]:
    devs = ["cpu"]
    if torch.cuda.is_available():
        devs.append("cuda")
    return devs


@pytest.fixture(params=_devices())
def device(request: pytest.FixtureRequest) -> str:
    """Every torch device present: 'cpu' always, 'cuda' where one exists."""
    return str(request.param)


@pytest.fixture(scope="session")
def panda():  # type: ignore[no-untyped-def]
    from cvmpc_ros.robot.model import build_panda_model

    return build_panda_model()


#: the shipped robot profiles (config/robots/)
ROBOTS = ("panda", "fr3")
_ROBOT_MODELS: dict[str, object] = {}


@pytest.fixture(params=ROBOTS)
def robot_model(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    """The model of each shipped robot profile (built once per session and profile)."""
    from cvmpc_ros.robot.model import build_robot_model

    name = str(request.param)
    if name not in _ROBOT_MODELS:
        _ROBOT_MODELS[name] = build_robot_model(name)
    return _ROBOT_MODELS[name]
