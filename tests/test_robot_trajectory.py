"""Fourier trajectories of eq. (15): the one-sample path equals the batched evaluation."""

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from workbench.robot.trajectory import load_trajectory


@pytest.mark.parametrize("name", ["test_1", "test_4", "ident_3", "demo_slow"])
def test_sample_equals_evaluate(name):
    traj = load_trajectory(Path(__file__).parents[1] / "scenarios" / "trajectories" / f"{name}.toml")
    t = np.linspace(0.0, 2 * traj.period, 37)
    q, dq, ddq = traj.evaluate(t)
    got = np.array([traj.sample(float(s)) for s in t]).T
    # same sums, different grouping: round-off of the largest term (~1e-14)
    assert_allclose(got, np.vstack([q, dq, ddq]), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["test_1", "demo_slow"])
def test_sampler_equals_sample_bit_for_bit(name):
    traj = load_trajectory(Path(__file__).parents[1] / "scenarios" / "trajectories" / f"{name}.toml")
    sampler = traj.sampler()
    for s in np.linspace(0.0, 2 * traj.period, 23):
        # the same compiled program: identical values, not just close
        assert list(sampler(float(s))) == traj.sample(float(s))
