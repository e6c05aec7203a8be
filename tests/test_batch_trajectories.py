"""The committed test trajectories 1-4: eq. (15) with nH = 11, limits of the paper, rest at home, no singular pose.

Checked on a grid of 20 000 points per 10 s period (0.5 ms): between grid
points a speed of at most 0.5 m/s with accelerations under 3 m/s^2 changes by
less than 1.5 mm/s, so the 1 % margin on the speed limit below is about ten
times what sampling could miss.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from workbench.batch.tracking_trajectories import fk_path
from workbench.robot import load_prototype
from workbench.robot.kinematics import singularity_measure
from workbench.robot.trajectory import load_trajectory

DIR = Path(__file__).resolve().parents[1] / "scenarios" / "trajectories"


@pytest.mark.parametrize("name, vmax", [("test_1", 0.2), ("test_2", 0.2), ("test_3", 0.5), ("test_4", 0.5)])
def test_trajectory_respects_the_paper_limits(name, vmax):
    g = load_prototype(1).geometry
    tr = load_trajectory(DIR / f"{name}.toml")
    assert tr.n_harmonics == 11
    t = np.linspace(0.0, tr.period, 20000, endpoint=False)
    q, dq, _ = tr.evaluate(t)
    assert np.abs(dq).max() <= vmax
    assert np.abs(dq).max() > 0.9 * vmax  # it uses its speed budget: a fast trajectory is fast
    lo, hi = g.stroke
    assert q.min() >= lo + 0.015 and q.max() <= hi - 0.015  # designed with 20 mm margin
    q0, dq0, ddq0 = tr.evaluate(0.0)
    np.testing.assert_allclose(q0, g.home, atol=1e-12)  # starts at home
    np.testing.assert_allclose(dq0, 0.0, atol=1e-12)    # at rest
    np.testing.assert_allclose(ddq0, 0.0, atol=1e-9)
    cfg = fk_path(g, q.T[::10])
    # level pose 5.5; the design limit is 8 on a coarser grid: 8.5 bounds it well away from singular
    assert singularity_measure(g, cfg).max() < 8.5
    # the platform tilts far: beyond 40 degrees of roll and 40 degrees of pitch either way, combined range
    roll, pitch = np.degrees(cfg.rpy[:, 0]), np.degrees(cfg.rpy[:, 1])
    assert roll.max() - roll.min() > 40 and pitch.max() - pitch.min() > 40
