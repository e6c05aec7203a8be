"""Table II: the regressor form computes the model's forces, its count is hand-checkable and falls with the size."""

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from workbench.robot.codegen import regressor_form_program
from workbench.robot.dynamics import PARAMETER_NAMES, regressor
from workbench.robot.friction import smooth_sign
from workbench.robot.kinematics import inverse_kinematics
from workbench.robot.dynamic_model import load_model
from workbench.study.opcount import count_regressor_form, rigid_basis
from workbench.study.paper_data import table_ii_total

from conftest import random_task_poses

MODELS = Path(__file__).resolve().parents[1] / "models" / "identified"
SLIDER_MASSES = [PARAMETER_NAMES.index(n) for n in ("m1", "m4", "m6")]
DRIVES = [PARAMETER_NAMES.index(n) for n in ("J1", "J2", "J3")]


@pytest.mark.parametrize("basis, additions, multiplications", [
    # slider i's mass: (ddq_i + g) * p, one row each: 3 additions, 3 multiplications
    ([{c: 1.0} for c in SLIDER_MASSES], 3, 3),
    # J_i: ddq_i * p: 3 multiplications, nothing to add
    ([{c: 1.0} for c in DRIVES], 0, 3),
    # both: per joint (ddq_i + g) p_m + ddq_i p_J: 2 additions, 2 multiplications
    ([{c: 1.0} for c in SLIDER_MASSES + DRIVES], 6, 6),
    # the three slider masses tied into one parameter (weights 1): one column per row, as the first case
    ([{c: 1.0 for c in SLIDER_MASSES}], 3, 3),
    # weights other than 1 cost their multiplication: ((ddq_i + g) * 0.5) * p
    ([{c: 0.5 for c in SLIDER_MASSES}], 3, 6),
])
def test_regressor_form_counts_by_hand(proto1, basis, additions, multiplications):
    cnt = regressor_form_program(proto1.geometry, basis).count()
    assert (cnt.additions, cnt.multiplications, cnt.functions) == (additions, multiplications, 0)


def test_regressor_form_computes_the_models_forces(proto1):
    # a committed model (tied parameters: weighted sums of columns) against its numpy forces without friction;
    # forces up to ~1e3 N, the same arithmetic on another parametrisation: 1e-8 N absolute
    g = proto1.geometry
    m = load_model(MODELS / "prototype1" / "complete.toml")
    f = regressor_form_program(g, rigid_basis(m)).compile("tau")
    keep = [j for j, row in enumerate(m.basis) if np.any(row[:73])]
    cfg = inverse_kinematics(g, *random_task_poses(8, 3))
    rng = np.random.default_rng(3)
    dq, ddq = rng.uniform(-0.5, 0.5, (8, 3)), rng.uniform(-5, 5, (8, 3))
    want = m.forces(g, cfg.q, dq, ddq, cfg) - m.friction_force(dq)
    sg = smooth_sign(dq, m.smoothing_velocity)
    got = np.array([f(*cfg.q[n], *cfg.phi[n], *dq[n], *ddq[n], *sg[n], *m.values[keep]) for n in range(8)])
    assert_allclose(got, want, rtol=0, atol=1e-8)


def test_regressor_form_count_falls_with_the_size(proto1):
    # the rigid-body and J columns that are not identically zero (a slider's first moments and inertias, a rod's
    # Ixx, Ixy, Iyy never enter the forces), removed one at a time (sliders, rods, platform, J): each smaller model costs strictly
    # fewer operations, as the reduction loop's nested sets do
    g = proto1.geometry
    cfg = inverse_kinematics(g, *random_task_poses(20, 5))
    rng = np.random.default_rng(5)
    w = regressor(g, cfg.q, rng.uniform(-0.5, 0.5, (20, 3)), rng.uniform(-5, 5, (20, 3)), cfg)
    size = np.abs(w[:, :, :73]).max(axis=(0, 1))  # round-off of the numpy model below 1e-9 of the largest
    cols = [int(c) for c in np.flatnonzero(size > 1e-9 * size.max())]
    assert len(cols) > 20
    ops = []
    for n in range(len(cols), 0, -1):
        c = regressor_form_program(g, [{k: 1.0} for k in cols[len(cols) - n:]]).count()
        ops.append((n, c.additions + c.multiplications, c.multiplications))
    assert all(a[1] > b[1] and a[2] > b[2] for a, b in zip(ops, ops[1:])), ops


@pytest.mark.parametrize("prototype", ["1", "2", "3"])
def test_committed_models_cost_follows_their_columns(prototype):
    # Model 2's columns are a subset of Model 1's: fewer columns cost fewer operations, the same columns the same
    from workbench.robot.prototype import load_prototype

    g = load_prototype(prototype).geometry
    m1, m2 = (load_model(MODELS / f"prototype{prototype}" / f"{k}.toml") for k in ("complete", "reduced"))
    c1, c2 = (count_regressor_form(k, g, m) for k, m in (("complete", m1), ("reduced", m2)))
    s1 = {tuple(sorted(b.items())) for b in rigid_basis(m1)}
    s2 = {tuple(sorted(b.items())) for b in rigid_basis(m2)}
    assert s2 <= s1
    assert (c2.operations < c1.operations) if s2 < s1 else (c2.operations == c1.operations)
    assert c2.n_parameters == len(s2)


def test_paper_totals_from_table_ii():
    assert (table_ii_total("complete"), table_ii_total("reduced")) == (5998, 574)


def test_table_ii_section_counts_each_model_beside_the_paper(tmp_path):
    # the committed models laid out as a study's identification; a Model 2 with fewer columns on seed 1
    import csv
    import shutil
    from dataclasses import replace

    from workbench.robot.dynamic_model import save_model
    from workbench.robot.prototype import load_prototype
    from workbench.study.identified import IdentificationJob, IdentificationSummary, model_folder
    from workbench.study.table_ii import table_ii_section

    idents = []
    for seed in (0, 1):
        folder = model_folder(tmp_path, IdentificationJob("1", seed, "1"))
        folder.mkdir(parents=True)
        shutil.copy(MODELS / "prototype1" / "complete.toml", folder / "complete.toml")
        m = load_model(MODELS / "prototype1" / "reduced.toml")
        if seed == 1:  # drop the first two parameters
            keep = list(range(2, m.size))
            m = replace(m, keys=tuple(m.keys[k] for k in keep), columns=tuple(m.columns[k] for k in keep),
                        values=m.values[keep], std=m.std[keep], combinations=tuple(m.combinations[k] for k in keep),
                        weights=tuple(m.weights[k] for k in keep) if m.weights else (),
                        covariance=None if m.covariance is None else m.covariance[np.ix_(keep, keep)])
        save_model(m, folder / "reduced.toml")
        complete_size = load_model(MODELS / "prototype1" / "complete.toml").size
        idents.append(IdentificationSummary("1", seed, "1", False, complete_size, m.size, list(m.keys), True, "", True,
                                            {}, [0, 0],
                                            [0, 0], 1.0, [], []))
    text = table_ii_section(idents, tmp_path, ["1"], tmp_path)
    assert "5998" in text and "574" in text and "10.4" in text
    with open(tmp_path / "table_ii.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["model"] for r in rows] == ["complete", "reduced"] and rows[0]["n_parameters"] == str(complete_size)
    g = load_prototype(1).geometry
    small = count_regressor_form("reduced", g, load_model(model_folder(tmp_path, IdentificationJob("1", 1, "1"))
                                                          / "reduced.toml"))
    full = int(rows[1]["regressor_additions"]) + int(rows[1]["regressor_multiplications"])
    assert small.operations < full
    # the other seed's Model 2, size and count, in the sentence that follows the table
    reduced_size = load_model(MODELS / "prototype1" / "reduced.toml").size
    assert f"{reduced_size - 2}: {small.operations}" in text and f"{reduced_size}: {full}" in text
