"""The batched assembly test of forward kinematics: each row judged as forward_kinematics judges it alone."""

import numpy as np
import pytest

from workbench.errors import WorkspaceError
from workbench.identification.base import _assembles_halving
from workbench.robot import kinematics as kin
from workbench.robot.prototype import load_prototype


@pytest.mark.parametrize("prototype", ["1", "3", "rig"])
def test_assembles_equals_forward_kinematics_row_by_row(prototype):
    g = load_prototype(prototype).geometry
    # the whole stroke: some rows are outside the workspace, so batches mix good and bad poses
    q = np.random.default_rng(3).uniform(g.stroke[0], g.stroke[1], (300, 3))
    alone = []
    for row in q:
        try:
            kin.forward_kinematics(g, row)
            alone.append(True)
        except WorkspaceError:
            alone.append(False)
    mask = kin.assembles(g, q)
    assert 0 < mask.sum() < len(q)  # the case is mixed
    assert mask.tolist() == alone
    # and the halving search the identification used before gives the same rows
    assert _assembles_halving(g, q).tolist() == alone
