"""Dynamics cross-check: the plant's applied forces vs the robot model's inverse dynamics.

The plant (Exudyn rigid bodies + coordinate and spherical-joint constraints) and the
robot model (numpy regressor, virtual power over the body Jacobians) are two
independent formulations. A stiff PD loop drives the plant along a smooth
trajectory; at the end of every step the force that was applied over it must
equal ``W(q, dq, ddq) Phi_true + friction(dq, dphi)`` at the plant's own
``q, dq, ddq`` (generalized-alpha's accelerations satisfy the equations of
motion at the end of the step, with the step's constant force).
"""

import numpy as np
import pytest


from workbench.plant import Plant
from workbench.robot import dynamics as dyn
from workbench.robot import friction as fr
from workbench.robot import kinematics as kin
from workbench.robot import load_prototype
from workbench.plant.exudyn_import import load_exudyn

# a required dependency: a broken install fails, it does not skip; imported as the plant imports it
# (its fast module where the CPU has AVX2), so that this process runs the plant's default module
load_exudyn()


def _drive(prototype, seconds=1.5, h=1e-3):
    """PD (2.5e5 N/m, 2.5e4 N s/m) plus gravity feedforward along a smooth multi-sine; returns arrays."""
    plant = Plant(prototype)
    out = plant.reset()
    g = prototype.geometry
    phase = np.array([0.0, 2.1, 4.2])
    qs, dqs, ddqs, taus = [], [], [], []
    for _ in range(int(round(seconds / h))):
        t = out.t + h
        qd = g.home + 0.04 * np.sin(2 * np.pi * 0.8 * t + phase) + 0.015 * np.sin(2 * np.pi * 2.3 * t + 2 * phase)
        dqd = 0.04 * 2 * np.pi * 0.8 * np.cos(2 * np.pi * 0.8 * t + phase) + 0.015 * 2 * np.pi * 2.3 * np.cos(
            2 * np.pi * 2.3 * t + 2 * phase)
        tau = 2.5e5 * (qd - out.q) + 2.5e4 * (dqd - out.dq) + 130.0
        out = plant.step(tau, h)
        qs.append(out.q), dqs.append(out.dq), ddqs.append(out.ddq), taus.append(out.tau)
    return tuple(np.array(a) for a in (qs, dqs, ddqs, taus))


def _model_forces(prototype, q, dq, ddq):
    g = prototype.geometry
    config = kin.forward_kinematics(g, q)
    w = dyn.regressor(g, q, dq, ddq, config=config)
    phi = dyn.parameter_vector(prototype, friction=False)
    tau = w[..., :73] @ phi[:73]  # rigid bodies and actuator inertia
    motion = kin.body_motion(g, config, dq, ddq)
    return tau + fr.actuator_friction(prototype, dq, motion.dphi, motion.jac_phi)


def _rms_relative(prototype):
    q, dq, ddq, tau = _drive(prototype)
    model = _model_forces(prototype, q, dq, ddq)
    skip = 5  # the first steps carry generalized-alpha's start-up of the PD transient
    res = tau[skip:] - model[skip:]
    return np.sqrt(np.mean(res**2)) / np.sqrt(np.mean(tau[skip:] ** 2)), np.abs(dq).max()


@pytest.mark.parametrize("case", ["p1-frictionless", "p1", "p2", "p3"])
def test_applied_forces_equal_regressor(case):
    """RMS of (applied - model) within 0.5 % of the RMS applied force (issue 3).

    Both models are exact rigid-body dynamics with the same friction law, so
    the residual is only the Newton tolerance (relative 1e-8) and the
    regularised friction's stiffness near zero speed; measured residuals are
    orders of magnitude below the 0.5 % the issue asks for (printed with -s).
    """
    n = {"p1-frictionless": 1, "p1": 1, "p2": 2, "p3": 3}[case]
    p = load_prototype(n)
    if case == "p1-frictionless":
        p = p.without_friction()
    rel, vmax = _rms_relative(p)
    print(f"{case}: RMS relative residual {rel:.3e}, max speed {vmax:.3f} m/s")
    assert vmax > 0.1  # the friction laws are exercised beyond their regularisation zone
    assert rel < 5e-3  # the bound
    assert rel < 1e-4  # ours: measured 2-3e-6, a factor 30 of margin against regressions
