"""Dynamics of the robot model: energy balance, statics, mass matrix, friction."""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from workbench.robot import geometry as geo
from workbench.robot.dynamics import (
    ACTUATOR_SLICE,
    N_PARAMETERS,
    PARAMETER_NAMES,
    coriolis_vector,
    friction_force,
    gravity_vector,
    inverse_dynamics,
    mass_matrix,
    parameter_vector,
    regressor,
)
from workbench.robot.friction import smooth_sign, stribeck_friction
from workbench.robot.kinematics import body_motion, forward_kinematics, inverse_kinematics
from workbench.robot.prototype import BodyInertia, load_prototype
from workbench.robot.consistency import energy_from_positions

from conftest import random_task_poses


def test_parameter_vector_names(proto1):
    phi = parameter_vector(proto1)
    assert len(PARAMETER_NAMES) == N_PARAMETERS == phi.size == 79
    named = dict(zip(PARAMETER_NAMES, phi))
    assert named["m1"] == 7.46 and named["m3"] == 12.56 and named["m7"] == 1.45
    assert_allclose(named["mx2"], 1.45 * 0.254)
    # rod: Izz about the revolute joint = 0.038 + m lx^2 (parallel axes)
    assert_allclose(named["Izz5"], 0.038 + 1.45 * 0.254**2)
    assert named["J2"] == 222.75 and named["Fc3"] == 247.97 and named["Fv1"] == 3267.45


def _weight_power_check_trajectory(t):
    a = np.array([0.06, 0.05, 0.07])
    w = np.array([2.3, 3.0, 1.6])
    ph = np.array([0.3, 1.1, 2.0])
    return (0.25 + a * np.sin(w * t + ph), a * w * np.cos(w * t + ph), -a * w**2 * np.sin(w * t + ph))


def test_actuator_power_equals_energy_rate(proto1):
    # P = dq . tau (regressor, true parameters, no friction) against dE/dt,
    # E from positions only. dE/dt by the fourth-order central difference with
    # H = 1e-3 s (truncation ~H^4 |E^(5)| ~ 1e-9 W); the nested velocity
    # differences (h = 1e-5 s) and FK round-off on E ~ 400 J add ~1e-7 W
    # (measured 8e-8 W). The power peaks at ~60 W; a 1 % error in the rod's
    # mx or Izz changes it by 1.4e-5 W and 9e-7 W, so 5e-7 W catches both.
    g = proto1.geometry
    phi = parameter_vector(proto1, friction=False)
    def energy(t):
        return energy_from_positions(proto1, lambda s: _weight_power_check_trajectory(s)[0], t)

    H = 1e-3
    worst = 0.0
    peak = 0.0
    for t in np.linspace(0.0, 3.0, 13):
        q, dq, ddq = _weight_power_check_trajectory(t)
        tau = regressor(g, q, dq, ddq)[0] @ phi
        power = dq @ tau
        rate = (8 * (energy(t + H) - energy(t - H)) - (energy(t + 2 * H) - energy(t - 2 * H))) / (12 * H)
        worst = max(worst, abs(power - rate))
        peak = max(peak, abs(power))
    assert peak > 10.0  # the check is not vacuous
    assert worst < 5e-7


def test_statics_sum_to_total_weight(proto1):
    # At rest the vertical rails carry the whole weight: sum(G) = 39.29 kg * 9.81.
    g = proto1.geometry
    phi = parameter_vector(proto1)
    cfg = inverse_kinematics(g, *random_task_poses(200, seed=1))
    grav = gravity_vector(g, phi, cfg.q, cfg)
    assert_allclose(grav.sum(axis=1), 385.4349, rtol=1e-12)
    assert_allclose(proto1.total_weight, 385.4349, rtol=1e-15)
    # the full regressor at rest gives G alone (friction and inertia vanish)
    zero = np.zeros_like(cfg.q)
    assert_allclose(regressor(g, cfg.q, zero, zero, cfg) @ phi, grav, rtol=1e-14, atol=1e-12)


def _rigid_body_mass_matrices(prototype, phi, n=300, seed=2):
    """M with the actuator inertias J set to zero (the bodies' part alone), at random workspace poses."""
    rb = np.array(phi, dtype=float)
    rb[ACTUATOR_SLICE] = 0.0
    g = prototype.geometry
    cfg = inverse_kinematics(g, *random_task_poses(n, seed=seed))
    return mass_matrix(g, rb, cfg.q, cfg), mass_matrix(g, phi, cfg.q, cfg)


@pytest.mark.parametrize("number", [1, 2, 3])
def test_rigid_body_mass_matrix_positive_definite_without_J(number):
    """M - diag(J) is symmetric positive definite, bounded below by the slider mass, at 300 random poses.

    J = 222.75 kg per joint would make M positive definite whatever the bodies; the bodies' part alone
    is ``m_slider I`` plus the rods' and the platform's kinetic energy (positive semidefinite), so its
    eigenvalues are at least the slider mass. Round-off of the matrices (entries up to ~1e2 kg): 1e-10 kg.
    """
    proto = load_prototype(number)
    phi = parameter_vector(proto)
    m_rb, m = _rigid_body_mass_matrices(proto, phi)
    assert_allclose(m, m_rb + np.diag(proto.J), rtol=0, atol=1e-10)  # J enters the diagonal only
    assert_allclose(m_rb, np.swapaxes(m_rb, 1, 2), rtol=0, atol=1e-11)
    eig = np.linalg.eigvalsh(m_rb)
    assert eig.min() > proto.slider.mass - 1e-10
    assert eig.max() < 1e3  # and not dominated by anything else


def test_rigid_body_definiteness_check_can_fail(proto1):
    """The same check rejects bodies whose inertia is not physical: the platform's mass made negative."""
    phi = parameter_vector(proto1)
    bad = phi.copy()
    bad[10 * geo.PLATFORM_BODY] = -bad[10 * geo.PLATFORM_BODY]
    m_rb, m = _rigid_body_mass_matrices(proto1, bad)
    assert np.linalg.eigvalsh(m_rb).min() < 0.0
    assert np.linalg.eigvalsh(m).min() > 0.0  # while M with J still looks positive definite


def test_model_terms_rebuild_the_regressor(proto1):
    # tau = M ddq + C + G + friction for any (q, dq, ddq): eqs. (6)-(12)
    g = proto1.geometry
    phi = parameter_vector(proto1)
    rng = np.random.default_rng(4)
    cfg = inverse_kinematics(g, *random_task_poses(50, seed=4))
    dq = rng.uniform(-0.5, 0.5, (50, 3))
    ddq = rng.uniform(-5, 5, (50, 3))
    tau = regressor(g, cfg.q, dq, ddq, cfg) @ phi
    m = mass_matrix(g, phi, cfg.q, cfg)
    rebuilt = (
        np.einsum("nij,nj->ni", m, ddq)
        + coriolis_vector(g, phi, cfg.q, dq, cfg)
        + gravity_vector(g, phi, cfg.q, cfg)
        + friction_force(phi, dq)
    )
    assert_allclose(rebuilt, tau, rtol=1e-12, atol=1e-9)


def test_non_contributing_inertias_do_not_matter(proto1):
    # Table III lists only what contributes: slider inertias, rod Ixx/Iyy and
    # the rods' off-axis centre of mass do not change the actuator forces.
    g = proto1.geometry
    other = replace(
        proto1,
        slider=BodyInertia(7.46, (0.0, 0.0, 0.0), (0.5, 0.4, 0.3, 0.01, 0.0, 0.02)),
        rod=BodyInertia(1.45, (0.254, 0.0, 0.0), (0.002, 0.05, 0.038, 0.0, 0.0, 0.0)),
    )
    cfg = inverse_kinematics(g, *random_task_poses(20, seed=5))
    rng = np.random.default_rng(5)
    dq, ddq = rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    w = regressor(g, cfg.q, dq, ddq, cfg)
    assert_allclose(w @ parameter_vector(other), w @ parameter_vector(proto1), rtol=1e-12, atol=1e-10)


def test_inverse_dynamics_includes_revolute_friction(proto3):
    g = proto3.geometry
    cfg = forward_kinematics(g, [0.2, 0.3, 0.25])
    dq = np.array([[0.2, -0.1, 0.05]])
    ddq = np.zeros((1, 3))
    motion = body_motion(g, cfg, dq, ddq)
    rigid = regressor(g, cfg.q, dq, ddq, cfg)[..., :73] @ parameter_vector(proto3)[:73]
    f = proto3.friction
    pris = stribeck_friction(dq, f.Fc, f.Fv, f.Fs, f.vs, f.ds, f.smoothing_velocity)
    rev = motion.jac_phi[0].T @ (np.array(proto3.revolute_friction.Fr) * smooth_sign(motion.dphi[0], 1e-3))
    assert_allclose(inverse_dynamics(proto3, cfg.q, dq, ddq, cfg), rigid + pris + rev, rtol=1e-13)
    assert np.abs(rev).max() > 1.0  # the revolute torques reach the actuators


@pytest.mark.parametrize("v, expected", [(0.0, 0.0), (5e-4, 0.5), (-2e-3, -1.0), (1.0, 1.0)])
def test_smooth_sign(v, expected):
    assert smooth_sign(v, 1e-3) == pytest.approx(expected)


def test_stribeck_limits():
    # at zero speed the level is Fs; far above vs it is Fc (plus viscous)
    f = stribeck_friction(np.array([1e-3, 10.0]), 300.0, 1500.0, 37.5, 0.0213, 1.0, 1e-3)
    assert f[0] == pytest.approx((300 + (37.5 - 300) * np.exp(-1e-3 / 0.0213)) + 1.5)
    assert f[1] == pytest.approx(300 + 15000, rel=1e-12)
