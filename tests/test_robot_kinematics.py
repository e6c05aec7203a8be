"""Kinematics of the robot model: round trips and finite-difference checks."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from workbench.errors import WorkspaceError
from workbench.robot import geometry as geo
from workbench.robot.kinematics import (
    body_motion,
    forward_kinematics,
    home_configuration,
    inverse_kinematics,
    singularity_measure,
)

from conftest import random_task_poses


def test_level_pose_rods_about_one_degree(proto1):
    # the paper's Table III geometry (the README's reading): the rods stand about 1 degree from vertical.
    c = home_configuration(proto1.geometry)
    assert_allclose(np.degrees(c.phi), -0.9919, atol=1e-3)
    assert_allclose(c.rpy, 0.0, atol=1e-14)


def test_ik_then_fk_round_trip(proto1):
    # 300 random poses; FK by Newton from the level pose. Newton stops at a
    # residual of 1e-13 lm^2 on the edge lengths; quadratic convergence puts the
    # coordinates at round-off (~1e-15 m), so 1e-12 leaves margin below 1e-10.
    g = proto1.geometry
    ik = inverse_kinematics(g, *random_task_poses(300))
    fk = forward_kinematics(g, ik.q)
    assert_allclose(fk.pose, ik.pose, rtol=0, atol=1e-12)
    assert_allclose(fk.phi, ik.phi, rtol=0, atol=1e-12)
    assert_allclose(fk.joints, ik.joints, rtol=0, atol=1e-12)
    # the spherical joints sit where the platform frame puts them
    origins, rot = fk.body_frames(g)
    s_local = geo.platform_joints(g.lm)
    s_world = origins[:, 2, None] + np.einsum("nij,lj->nli", rot[:, 2], s_local)
    assert_allclose(s_world, fk.joints, atol=1e-12)
    # every rod has its length and lies in its leg's plane
    b = g.rb * geo.radial_axes() + fk.q[:, :, None] * np.array([0, 0, 1.0])
    assert_allclose(np.linalg.norm(fk.joints - b, axis=2), g.lr, rtol=1e-13)
    assert_allclose(np.einsum("li,nli->nl", geo.tangential_axes(), fk.joints), 0.0, atol=1e-13)


def test_fk_warm_start_converges_in_few_iterations(proto1):
    g = proto1.geometry
    z, roll, pitch = 0.9, np.linspace(0, 0.2, 201), np.linspace(0, -0.15, 201)
    ik = inverse_kinematics(g, z, roll, pitch)
    prev = forward_kinematics(g, ik.q[0])
    worst = 0
    for k in range(1, 201):  # a 1 kHz controller sees steps like these
        prev = forward_kinematics(g, ik.q[k], guess=prev)
        worst = max(worst, prev.iterations)
    assert worst <= 3


@pytest.mark.parametrize("q", [[0.0, 0.5, 0.5], [0.6, 0.2, 0.2], [np.nan, 0.2, 0.2]])
def test_fk_refuses_stroke_and_workspace(proto1, q):
    with pytest.raises(WorkspaceError):
        forward_kinematics(proto1.geometry, q)


def test_fk_outside_workspace_without_stroke_check(proto1):
    # slider positions 1.2 m apart cannot be spanned by a 0.52 m platform
    with pytest.raises(WorkspaceError, match="workspace"):
        forward_kinematics(proto1.geometry, [0.0, 1.2, 0.3], check_stroke=False)


def test_ik_refuses_pose_past_stroke(proto1):
    with pytest.raises(WorkspaceError, match="stroke"):
        inverse_kinematics(proto1.geometry, 1.05, 0.5, 0.0)
    with pytest.raises(WorkspaceError):
        inverse_kinematics(proto1.geometry, np.nan, 0.0, 0.0, check_stroke=False)


def test_singularity_measure_finite_in_workspace(proto1):
    g = proto1.geometry
    ik = inverse_kinematics(g, *random_task_poses(100, seed=3))
    cond = singularity_measure(g, ik)
    assert np.all(np.isfinite(cond)) and cond.max() < 50


def _trajectory(t):
    """A smooth slider trajectory inside the stroke, with its derivatives."""
    a = np.array([0.05, 0.04, 0.06])
    w = np.array([2.0, 3.1, 1.7])
    ph = np.array([0.0, 1.0, 2.0])
    q = 0.25 + a * np.sin(w * t + ph)
    dq = a * w * np.cos(w * t + ph)
    ddq = -a * w**2 * np.sin(w * t + ph)
    return q, dq, ddq


def _angular_velocity(r_minus, r_plus, h):
    # skew part of dR/dt R^T by central differences
    rdot = (r_plus - r_minus) / (2 * h)
    r = 0.5 * (r_plus + r_minus)
    s = rdot @ np.swapaxes(r, -1, -2)
    return np.stack([s[..., 2, 1] - s[..., 1, 2], s[..., 0, 2] - s[..., 2, 0], s[..., 1, 0] - s[..., 0, 1]], -1) / 2


@pytest.mark.parametrize("t", [0.1, 0.7, 1.9])
def test_velocities_and_accelerations_match_finite_differences(proto1, t):
    # Central differences with h = 1e-5 s: truncation ~ h^2 * (third derivative)
    # ~ 1e-10 relative; FK round-off 1e-15 m / h ~ 1e-10 m/s. Velocities are
    # checked to 1e-7 m/s (or rad/s), accelerations (differences of analytical
    # velocities) to 1e-5.
    g = proto1.geometry
    h = 1e-5
    (qm, _, _), (q0, dq0, ddq0), (qp, _, _) = (_trajectory(t - h), _trajectory(t), _trajectory(t + h))
    cm, c0, cp = (forward_kinematics(g, q) for q in (qm, q0, qp))
    om, rm = cm.body_frames(g)
    op, rp = cp.body_frames(g)
    m0 = body_motion(g, c0, dq0, ddq0)
    assert_allclose(m0.v[0], ((op - om) / (2 * h))[0], atol=1e-7)
    assert_allclose(m0.w[0], _angular_velocity(rm, rp, h)[0], atol=1e-7)
    assert_allclose(m0.dphi[0], ((cp.phi - cm.phi) / (2 * h))[0], atol=1e-7)
    # Jacobians reproduce the velocities
    assert_allclose(np.einsum("nbij,nj->nbi", m0.jac_v, np.atleast_2d(dq0)), m0.v, atol=1e-14)
    assert_allclose(np.einsum("nbij,nj->nbi", m0.jac_w, np.atleast_2d(dq0)), m0.w, atol=1e-14)
    # accelerations: differences of the analytical velocities
    mm = body_motion(g, cm, _trajectory(t - h)[1], _trajectory(t - h)[2])
    mp = body_motion(g, cp, _trajectory(t + h)[1], _trajectory(t + h)[2])
    assert_allclose(m0.a, (mp.v - mm.v) / (2 * h), atol=1e-5)
    assert_allclose(m0.alpha, (mp.w - mm.w) / (2 * h), atol=1e-5)
    assert_allclose(m0.ddphi, (mp.dphi - mm.dphi) / (2 * h), atol=1e-5)


def test_jacobian_columns_match_finite_differences(proto1):
    # Column k of each body Jacobian is the body's velocity for dq = e_k: compare
    # with the displacement of the body frames for a small step of slider k.
    g = proto1.geometry
    q0 = np.array([0.21, 0.3, 0.27])
    c0 = forward_kinematics(g, q0)
    m0 = body_motion(g, c0, np.zeros(3), np.zeros(3))
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        om, rm = forward_kinematics(g, q0 - e).body_frames(g)
        op, rp = forward_kinematics(g, q0 + e).body_frames(g)
        assert_allclose(m0.jac_v[0, :, :, k], ((op - om) / (2 * h))[0], atol=1e-8)
        assert_allclose(m0.jac_w[0, :, :, k], _angular_velocity(rm, rp, h)[0], atol=1e-8)
