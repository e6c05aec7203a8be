"""Shared fixtures: the paper's prototypes and random poses across the workspace."""

import os

import numpy as np
import pytest

from workbench.robot import load_prototype

# as the command line does (workbench --native-kernels on, its default): the tests run the workbench
# with native kernels, explicitly; tests of the switch itself set it their way
os.environ.setdefault("WORKBENCH_NATIVE", "1")


@pytest.fixture(scope="session")
def proto1():
    return load_prototype(1)


@pytest.fixture(scope="session")
def proto3():
    return load_prototype(3)


def random_task_poses(n: int, seed: int = 0):
    """Random (z, roll, pitch) inside the workspace of the paper's geometry.

    z within +-0.15 m of the level height, tilts within +-0.25 rad: every such
    pose keeps the sliders inside the stroke [0, 0.5] m.
    """
    rng = np.random.default_rng(seed)
    z = 0.9169 + rng.uniform(-0.15, 0.15, n)
    roll = rng.uniform(-0.25, 0.25, n)
    pitch = rng.uniform(-0.25, 0.25, n)
    return z, roll, pitch
