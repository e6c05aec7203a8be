"""Gain design and loop margins of workbench.control.gains against python-control and closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

import control

from workbench.control.controller import Controller
from workbench.control.spec import ControllerSpec
from workbench.control.gains import closed_loop_bandwidth_hz, design_gains, loop_margins, loop_transfer


@pytest.mark.parametrize("mass", [250.0, 1.0])          # PD / PD+ joint, computed torque
@pytest.mark.parametrize("bandwidth_hz, damping", [(2.0, 0.7), (5.0, 1.0), (12.0, 1.5)])
def test_designed_gains_give_the_requested_bandwidth_and_damping(mass, bandwidth_hz, damping):
    d = design_gains((mass,) * 3, bandwidth_hz, damping)
    closed = control.feedback(loop_transfer(mass, d.kp[0], d.kd[0]), 1)
    # control.bandwidth bisects the -3 dB point to ~1e-8 relative; damp() is exact to round-off
    np.testing.assert_allclose(closed_loop_bandwidth_hz(mass, d.kp[0], d.kd[0]), bandwidth_hz, rtol=1e-6)
    # the closed-loop poles are the roots of s^2 + 2 zeta wn s + wn^2 (for zeta > 1 two real
    # poles, which control.damp lists with damping 1 each): compare sum and product
    poles = np.asarray(control.poles(closed))
    wn = d.natural_frequency
    np.testing.assert_allclose(-poles.sum().real, 2 * damping * wn, rtol=1e-9)
    np.testing.assert_allclose(np.prod(poles).real, wn * wn, rtol=1e-9)
    if damping <= 1.0:
        np.testing.assert_allclose(control.damp(closed, doprint=False)[1], damping, rtol=1e-6)
    np.testing.assert_allclose(d.kp[0], mass * d.natural_frequency**2, rtol=1e-12)


@pytest.mark.parametrize("mass, kp, kd", [(250.0, 2.5e5, 2.5e4), (251.5, 1.6e5, 1.27e4), (1.0, 987.0, 63.0)])
def test_margins_match_closed_forms(mass, kp, kd):
    h = 1e-3
    (cont,) = loop_margins((mass,) * 3, kp, kd)[:1]
    (samp,) = loop_margins((mass,) * 3, kp, kd, h)[:1]
    # continuous L = (Kd s + Kp)/(m s^2): the phase never reaches -180 deg (infinite gain
    # margin); at the crossover |Kd j w + Kp| = m w^2 the phase margin is atan(Kd w / Kp)
    assert math.isinf(cont.gain_margin) and cont.stable
    w = cont.crossover_hz * 2 * math.pi
    np.testing.assert_allclose(abs(complex(kp, kd * w)), mass * w * w, rtol=1e-6)
    np.testing.assert_allclose(cont.phase_margin_deg, math.degrees(math.atan2(kd * w, kp)), rtol=1e-6)
    # sampled with a ZOH, the position part h^2 (z + 1) / (2 m (z - 1)^2) vanishes at
    # z = -1 and the velocity part is -Kd h / (2 m) there: gain margin 2 m / (Kd h)
    np.testing.assert_allclose(samp.gain_margin, 2 * mass / (kd * h), rtol=1e-9)
    assert samp.stable and samp.phase_margin_deg < cont.phase_margin_deg


def test_too_much_derivative_gain_is_flagged_unstable():
    # Kd h / (2 m) > 1: the sampled loop is unstable (gain margin < 1)
    (m,) = loop_margins((250.0,) * 3, 2.5e5, 6.0e5, 1e-3)[:1]
    assert not m.stable and m.gain_margin < 1.0


def test_linearise_designs_on_the_mass_matrix_at_the_start_pose():
    setup = Controller(ControllerSpec("pdplus", 1.0, 1.0, "true", prototype="1", bandwidth_hz=8.0, damping=1.0),
                       q0=(0.25, 0.25, 0.25))
    m = setup.model.mass_matrix(setup.geometry, np.full(3, 0.25))[0]
    np.testing.assert_allclose(setup.masses, np.diag(m), rtol=1e-12)
    # about 250 kg per joint: 222.75 kg actuator inertia + slider 7.46 kg + rod and platform shares
    assert all(240.0 < x < 260.0 for x in setup.masses)
    np.testing.assert_allclose(setup.kp, np.diag(m) * setup.design.natural_frequency**2, rtol=1e-12)
    ct = Controller(ControllerSpec("computed_torque", 1.0, 1.0, "true", prototype="1", bandwidth_hz=8.0),
                    q0=(0.25,) * 3)
    np.testing.assert_allclose(ct.masses, 1.0)
    np.testing.assert_allclose(ct.kp, ct.design.natural_frequency**2, rtol=1e-12)
