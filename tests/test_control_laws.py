"""Control laws of workbench.control against the direct formulas on the numpy robot model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.control.controller import Controller
from workbench.control.evaluation import ModelEvaluator
from workbench.robot.closed_form import rod_angle_jacobian
from workbench.control.spec import ControllerError, ControllerSpec
from workbench.errors import ModelFileError
from workbench.robot import closed_form as cf
from workbench.robot import load_prototype
from workbench.robot.friction import actuator_friction
from workbench.robot.kinematics import body_motion, forward_kinematics
from workbench.robot.dynamic_model import save_model, true_model

KP = np.array([2.5e5, 2.0e5, 3.0e5])
KD = np.array([2.5e4, 2.2e4, 2.8e4])


def _states(n: int, seed: int):
    """Random measured and reference states near the home pose (inside the stroke)."""
    rng = np.random.default_rng(seed)
    q = 0.25 + rng.uniform(-0.05, 0.05, (n, 3))
    dq = rng.uniform(-0.2, 0.2, (n, 3))
    qd = q + rng.uniform(-2e-3, 2e-3, (n, 3))
    dqd = dq + rng.uniform(-0.02, 0.02, (n, 3))
    ddqd = rng.uniform(-2.0, 2.0, (n, 3))
    return q, dq, qd, dqd, ddqd


def _direct_terms(proto, model, friction, q, dq):
    """M, C, G from the batched numpy model and the friction the controller should compensate."""
    g = proto.geometry
    m = model.mass_matrix(g, q)[0]
    c = model.coriolis_vector(g, q, dq)[0]
    grav = model.gravity_vector(g, q)[0]
    if friction == "none":
        f = np.zeros(3)
    elif friction == "model":
        f = model.friction_force(dq)[0]
    else:
        motion = body_motion(g, forward_kinematics(g, q), dq, np.zeros(3))
        f = actuator_friction(proto, dq[None], motion.dphi, motion.jac_phi)[0]
    return m, c, grav, f


# Both sides sum the same products of the same model in a different order (scalar
# straight-line code vs batched numpy): forces of ~1e3 N agree to ~1e-12 N; 1e-9 leaves
# room for round-off growth without hiding a wrong term (a missing term is >= 1e-3 N).
ATOL, RTOL = 1e-9, 1e-9


@pytest.mark.parametrize("proto_id, friction", [(1, "model"), (1, "prototype"), (1, "none"),
                                                (3, "prototype"), (3, "model"), (2, "prototype")])
@pytest.mark.parametrize("variant", ["pdplus", "computed_torque"])
def test_model_based_laws_equal_direct_formulas(proto_id, friction, variant):
    proto = load_prototype(proto_id)
    model = true_model(proto)
    kp, kd = (KP, KD) if variant == "pdplus" else (KP / 250.0, KD / 250.0)
    ctrl = Controller(ControllerSpec(variant, tuple(kp), tuple(kd), model, friction), proto.geometry, proto)
    for q, dq, qd, dqd, ddqd in zip(*_states(6, seed=proto_id)):
        tau = np.array(ctrl.torque(tuple(q), tuple(dq), tuple(qd), tuple(dqd), tuple(ddqd)))
        m, c, grav, f = _direct_terms(proto, model, friction, q, dq)
        e, de = q - qd, dq - dqd
        if variant == "pdplus":  # eq. (13) plus friction compensation
            ref = m @ ddqd + c + grav + f - kp * e - kd * de
        else:
            ref = m @ (ddqd - kp * e - kd * de) + c + grav + f
        np.testing.assert_allclose(tau, ref, rtol=RTOL, atol=ATOL)


def test_pd_is_plain_pd():
    spec = ControllerSpec("pd", tuple(KP), tuple(KD))
    ctrl = Controller(spec, load_prototype(1).geometry)
    for q, dq, qd, dqd, ddqd in zip(*_states(4, seed=7)):
        tau = ctrl.torque(tuple(q), tuple(dq), tuple(qd), tuple(dqd), tuple(ddqd))
        # the same arithmetic in another order: equal to round-off of 1e3 N values
        np.testing.assert_allclose(tau, -KP * (q - qd) - KD * (dq - dqd), rtol=1e-12, atol=1e-9)
    assert ctrl.evaluator is None  # no model, no forward kinematics


def test_stribeck_compensation_differs_from_its_linear_asymptote():
    # Prototype 3's own law (Stribeck + revolute) is not the linear Fc, Fv model: at low
    # speed exp(-|v|/vs) ~ 1 moves the level from Fc towards Fs (hundreds of N).
    proto = load_prototype(3)
    model = true_model(proto)
    ev_p = ModelEvaluator(proto.geometry, model, "prototype", proto)
    ev_m = ModelEvaluator(proto.geometry, model, "model")
    q, dq = (0.25, 0.26, 0.24), (0.005, -0.004, 0.003)
    phi = ev_p.solve_fk(q)
    diff = np.subtract(ev_p.friction_force(q, phi, dq), ev_m.friction_force(q, phi, dq))
    assert np.all(np.abs(diff) > 50.0)


def test_rod_angle_jacobian_matches_body_motion():
    proto = load_prototype(1)
    g = proto.geometry
    c = cf.constants(g)
    for q in _states(5, seed=3)[0]:
        config = forward_kinematics(g, q)
        jac = np.array(rod_angle_jacobian(c, tuple(q), tuple(config.phi[0])))
        ref = body_motion(g, config, np.zeros(3), np.zeros(3)).jac_phi[0]
        # two exact formulas for the same 3x3 solve: round-off only (entries ~1)
        np.testing.assert_allclose(jac, ref, rtol=1e-10, atol=1e-12)


def test_warm_started_fk_tracks_a_path():
    proto = load_prototype(1)
    g = proto.geometry
    ev = ModelEvaluator(g, true_model(proto), "model")
    t = np.linspace(0.0, 1.0, 201)
    path = 0.25 + 0.04 * np.column_stack([np.sin(2 * t), np.sin(3 * t + 1) - math.sin(1), np.sin(5 * t)])
    for q in path:
        phi = ev.solve_fk(tuple(q))
        # both converge to |edge^2 - lm^2| < 1e-13 lm^2: angles agree to ~1e-12 rad
        np.testing.assert_allclose(phi, forward_kinematics(g, q).phi[0], atol=1e-11)
    # warm start: about two Newton iterations plus the converged check per step
    assert ev.stats.fk_iterations <= 3 * len(path)


def test_model_file_uses_its_own_friction_columns(tmp_path):
    proto = load_prototype(1)
    path = save_model(true_model(proto), tmp_path / "identified.toml")
    spec = ControllerSpec("pdplus", 2.5e5, 2.5e4, str(path), prototype="1")
    assert spec.friction == "model"
    ctrl = Controller(spec, q0=(0.25, 0.25, 0.25))
    q, dq, qd, dqd, ddqd = (x[0] for x in _states(1, seed=5))
    tau = ctrl.torque(tuple(q), tuple(dq), tuple(qd), tuple(dqd), tuple(ddqd))
    m, c, grav, f = _direct_terms(proto, ctrl.model, "model", q, dq)
    ref = m @ ddqd + c + grav + f - 2.5e5 * (q - qd) - 2.5e4 * (dq - dqd)
    np.testing.assert_allclose(tau, ref, rtol=RTOL, atol=ATOL)


GOOD = dict(variant="pdplus", kp=2.5e5, kd=2.5e4, model="true", prototype="1")


@pytest.mark.parametrize("change, error, text", [
    (dict(variant="pid"), ControllerError, "variant"),
    (dict(kp=(2.5e5, 0.0, 2.5e5)), ControllerError, "Kp2"),
    (dict(kd=(2.5e4, 2.5e4, -1.0)), ControllerError, "Kd3"),
    (dict(bandwidth_hz=5.0, damping=0.0), ControllerError, "damping"),
    (dict(friction="exact"), ControllerError, "friction_compensation"),
    (dict(prototype=""), ControllerError, "prototype"),
    (dict(model="/nonexistent/model.toml"), ModelFileError, "model file not found"),
    (dict(prototype="9"), ModelFileError, "prototype file not found"),
])
def test_bad_settings_give_one_clear_line(change, error, text):
    with pytest.raises(error) as info:
        Controller(ControllerSpec(**{**GOOD, **change}), q0=(0.25, 0.25, 0.25))
    assert text in str(info.value) and "\n" not in str(info.value)


def test_fk_outside_the_stroke_is_a_controller_error():
    ctrl = Controller(ControllerSpec(**GOOD), q0=(0.25, 0.25, 0.25))
    with pytest.raises(ControllerError, match="outside the stroke"):
        ctrl.torque((0.25, 0.7, 0.25), (0.0,) * 3, (0.25,) * 3, (0.0,) * 3, (0.0,) * 3)
    with pytest.raises(ControllerError, match="finite"):
        ctrl.torque((0.25, math.nan, 0.25), (0.0,) * 3, (0.25,) * 3, (0.0,) * 3, (0.0,) * 3)
