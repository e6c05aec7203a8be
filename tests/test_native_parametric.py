"""The parametric native controller: one compiled FMU for every model of the same columns, the Python controller's floats.

The model's values are the FMU's ``theta_`` parameters (set per run), the rest of the law folded in as the
Python controller evaluates it (workbench/fmu/native_folded.py). Checked to the last bit, per step, against
the Python controller on recorded-like inputs: the committed Prototype 2 models, draws from Model 1's
covariance (values of every sign and size), the prototype's true model with its own friction law, and
friction compensation off; and that draws share one FMU.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from workbench.control.spec import ControllerSpec
from workbench.fmu.native_build import native_controller_source, write_native_controller
from workbench.fmu.native_folded import parametric_model
from workbench.robot.dynamic_model import load_model, true_model
from workbench.robot.kinematics import inverse_kinematics
from workbench.robot.prototype import load_prototype
from workbench.study.robustness_study import draw_parameters
from controller_forces import fmu_forces, python_forces

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models" / "identified" / "prototype2"
GAINS = {"pd": (2.5e5, 2.5e4), "pdplus": (2.5e5, 2.5e4), "computed_torque": (900.0, 60.0)}

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None, reason="needs a C compiler")


@pytest.fixture(scope="module")
def proto2():
    return load_prototype("2")


def _inputs(proto, n=300):
    g = proto.geometry
    t = np.arange(n) * 1e-3
    cfg = inverse_kinematics(g, 0.9 + 0.02 * np.sin(3 * t), 0.15 * np.sin(2 * t), -0.1 * np.sin(1.5 * t))
    qd = cfg.q
    dqd = np.gradient(qd, t, axis=0)
    ddqd = np.gradient(dqd, t, axis=0)
    rng = np.random.default_rng(5)
    q = qd + rng.normal(0, 2e-5, qd.shape)
    dq = dqd + rng.normal(0, 1e-3, qd.shape)  # through zero and the Coulomb ramp
    return np.hstack([q, dq, qd, dqd, ddqd])




def _models(proto):
    complete = load_model(MODELS / "complete.toml")
    draws = draw_parameters(complete.values, complete.covariance, 2, seed=3)
    return {"complete": complete, "reduced": load_model(MODELS / "reduced.toml"),
            "consistent": load_model(MODELS / "consistent.toml"),
            "draw0": replace(complete, values=draws[0], covariance=None),
            "draw1": replace(complete, values=draws[1], covariance=None), "true": true_model(proto)}


def _spec(variant, model, friction, proto):
    spec = ControllerSpec(variant, *GAINS[variant], model, friction, prototype=proto)
    return spec


@pytest.mark.parametrize("variant, which, friction", [
    ("pdplus", "complete", "model"), ("pdplus", "reduced", "model"), ("pdplus", "consistent", "model"),
    ("pdplus", "draw0", "model"), ("pdplus", "draw1", "none"), ("computed_torque", "draw1", "model"),
    ("pdplus", "true", "prototype"), ("pd", "complete", "model")])
def test_parametric_native_equals_python_controller_bit_for_bit(proto2, tmp_path, variant, which, friction):
    model = _models(proto2)[which]
    spec = _spec(variant, model, friction, proto2)
    template, values = parametric_model(model, spec.friction)
    path = write_native_controller(replace(spec, model=template), proto2.geometry, tmp_path / "c.fmu",
                                   fold_model=True, parametric=True)
    u = _inputs(proto2)
    params = {f"theta_{k}": float(v) for k, v in zip(template.keys, values)}
    assert_array_equal(fmu_forces(path, u, params), python_forces(spec, proto2, u))


def test_draws_share_one_source_and_the_folded_form_does_not(proto2):
    models = _models(proto2)
    src = {}
    for which in ("complete", "draw0", "draw1"):
        spec = _spec("pdplus", models[which], "model", proto2)
        template, _ = parametric_model(models[which], spec.friction)
        src[which] = native_controller_source(replace(spec, model=template), proto2.geometry, fold_model=True,
                                              parametric=True).c_source
        src[which + "-folded"] = native_controller_source(spec, proto2.geometry, fold_model=True).c_source
    assert src["complete"] == src["draw0"] == src["draw1"]
    assert len({src["complete-folded"], src["draw0-folded"], src["draw1-folded"]}) == 3


def test_a_zero_value_changes_the_columns(proto2):
    complete = _models(proto2)["complete"]
    v = complete.values.copy()
    v[0] = 0.0
    a, _ = parametric_model(complete, "model")
    b, _ = parametric_model(replace(complete, values=v), "model")
    assert len(b.columns) == len(a.columns) - 1
