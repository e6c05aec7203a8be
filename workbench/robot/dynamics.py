"""Inverse-dynamics regressor of the 3-PRS and the model terms M, C, G built from it.

The actuator forces are linear in the dynamic parameters (eq. 4 of the paper),

    tau = W(q, dq, ddq) @ Phi,

with ``Phi`` the 10 standard inertial parameters of each of the 7 bodies
(``m, mx, my, mz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz`` in the body frame, inertia
about the frame's origin), the actuator inertia ``J`` of each joint and the
linear friction parameters ``Fc, Fv`` of each prismatic joint: 79 parameters,
named by :data:`PARAMETER_NAMES`.

The constraint forces are eliminated by projecting each body's Newton-Euler
wrench onto the independent coordinates with the body's velocity Jacobian
(virtual power), which is equivalent to the coordinate partitioning of eq. (3).

``M``, ``C`` and ``G`` follow from the regressor as in eqs. (7)-(12):
``G = W(q, 0, 0) Phi``, column ``k`` of ``M`` is ``W(q, 0, e_k) Phi - G``, and
``C = W(q, dq, 0) Phi - G`` (rigid-body and actuator columns only; friction
is kept apart in :func:`friction_force`). Because the accelerations of the
dependent bodies are derived from the constraints inside the regressor, the
bias term ``D^s (A_q^s)^{-1} b`` of eq. (10) is already part of ``C``.

This regressor is the batched numpy *reference implementation*, a second
algorithm beside the one definition (:mod:`workbench.robot.closed_form`, whose
traced programs :mod:`workbench.robot.codegen` builds): the generated code is
tested against it (``tests/test_robot_codegen.py``), so the two derivations
check each other. Its forward kinematics is :mod:`workbench.robot.kinematics`'s,
with the definition's constants.
"""

from __future__ import annotations

import numpy as np

from workbench.robot import geometry as geo
from workbench.robot.friction import smooth_sign
from workbench.robot.kinematics import BodyMotion, Configuration, body_motion, forward_kinematics
from workbench.robot.prototype import Geometry, Prototype

__all__ = [
    "INERTIAL_NAMES",
    "PARAMETER_NAMES",
    "N_PARAMETERS",
    "RIGID_BODY_SLICE",
    "ACTUATOR_SLICE",
    "FRICTION_SLICE",
    "parameter_vector",
    "body_regressor",
    "regressor",
    "regressor_from_motion",
    "gravity_vector",
    "mass_matrix",
    "mass_matrix_regressor",
    "mass_matrix_from_regressor",
    "coriolis_vector",
    "friction_force",
    "inverse_dynamics",
]

#: The 10 standard inertial parameters of one body, in regressor order.
INERTIAL_NAMES = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")

#: Names of all parameters: ``m1 .. Izz7`` (paper body numbers), ``J1..J3``,
#: then ``Fc1, Fv1, Fc2, Fv2, Fc3, Fv3``.
PARAMETER_NAMES = tuple(
    [f"{p}{b}" for b in range(1, 8) for p in INERTIAL_NAMES]
    + [f"J{i}" for i in range(1, 4)]
    + [f"{p}{i}" for i in range(1, 4) for p in ("Fc", "Fv")]
)
N_PARAMETERS = len(PARAMETER_NAMES)
RIGID_BODY_SLICE = slice(0, 70)
ACTUATOR_SLICE = slice(70, 73)
FRICTION_SLICE = slice(73, 79)
_MODEL_SLICE = slice(0, 73)  # rigid bodies and actuators: what M, C, G contain


def parameter_vector(prototype: Prototype, friction: bool = True) -> np.ndarray:
    """The prototype's true parameter vector ``Phi``, shape (79,).

    Parameters
    ----------
    prototype : Prototype
    friction : bool
        Include ``Fc, Fv`` of the linear model. For a Stribeck prototype the
        linear model is not exact; its ``Fc`` and ``Fv`` are then taken as the
        high-speed asymptote of eq. (14) (``Fc`` and ``Fv``).

    Returns
    -------
    ndarray, shape (79,)
    """
    phi = np.zeros(N_PARAMETERS)
    per_body = {s: prototype.slider for s in geo.SLIDER_BODIES}
    per_body.update({r: prototype.rod for r in geo.ROD_BODIES})
    per_body[geo.PLATFORM_BODY] = prototype.platform
    for b, inertia in per_body.items():
        phi[10 * b : 10 * b + 10] = inertia.standard_parameters()
    phi[ACTUATOR_SLICE] = prototype.J
    if friction and prototype.friction.model != "none":
        phi[73::2] = prototype.friction.Fc
        phi[74::2] = prototype.friction.Fv
    return phi


def _skew(x: np.ndarray) -> np.ndarray:
    s = np.zeros(x.shape + (3,))
    s[..., 0, 1], s[..., 0, 2] = -x[..., 2], x[..., 1]
    s[..., 1, 0], s[..., 1, 2] = x[..., 2], -x[..., 0]
    s[..., 2, 0], s[..., 2, 1] = -x[..., 1], x[..., 0]
    return s


def _inertia_operator(x: np.ndarray) -> np.ndarray:
    """``L(x)`` with ``I @ x = L(x) @ [Ixx, Ixy, Ixz, Iyy, Iyz, Izz]``."""
    out = np.zeros(x.shape + (6,))
    x1, x2, x3 = x[..., 0], x[..., 1], x[..., 2]
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = x1, x2, x3
    out[..., 1, 1], out[..., 1, 3], out[..., 1, 4] = x1, x2, x3
    out[..., 2, 2], out[..., 2, 4], out[..., 2, 5] = x1, x2, x3
    return out


def body_regressor(w, alpha, a, g) -> tuple[np.ndarray, np.ndarray]:
    """Newton-Euler regressors of a body's wrench at its frame origin.

    All inputs are in body coordinates, shape (..., 3): angular velocity,
    angular acceleration, linear acceleration of the origin, gravity vector.

    Returns
    -------
    y_f, y_n : ndarray, shape (..., 3, 10)
        ``f = y_f @ phi_b`` and ``n = y_n @ phi_b``: the force and the moment
        about the origin that produce the motion against gravity.
    """
    ag = a - g
    y_f = np.zeros(w.shape[:-1] + (3, 10))
    y_n = np.zeros(w.shape[:-1] + (3, 10))
    sw = _skew(w)
    y_f[..., :, 0] = ag
    y_f[..., :, 1:4] = _skew(alpha) + sw @ sw
    y_n[..., :, 1:4] = -_skew(ag)
    y_n[..., :, 4:10] = _inertia_operator(alpha) + sw @ _inertia_operator(w)
    return y_f, y_n


def regressor_from_motion(
    motion: BodyMotion, dq, ddq, gravity: float, smoothing_velocity: float = 1e-3
) -> np.ndarray:
    """The regressor ``W``, shape (N, 3, 79), from precomputed body motion."""
    rot = motion.rotations
    n = rot.shape[0]
    dq = np.broadcast_to(np.atleast_2d(np.asarray(dq, dtype=float)), (n, 3))
    ddq = np.broadcast_to(np.atleast_2d(np.asarray(ddq, dtype=float)), (n, 3))
    rt = np.swapaxes(rot, -1, -2)
    w_b = np.einsum("nbij,nbj->nbi", rt, motion.w)
    al_b = np.einsum("nbij,nbj->nbi", rt, motion.alpha)
    a_b = np.einsum("nbij,nbj->nbi", rt, motion.a)
    g_b = rt[..., 2] * -gravity  # R^T (0, 0, -g)
    y_f, y_n = body_regressor(w_b, al_b, a_b, g_b)
    jv_b = rt @ motion.jac_v
    jw_b = rt @ motion.jac_w
    w_bodies = np.einsum("nbkq,nbkp->nqbp", jv_b, y_f) + np.einsum("nbkq,nbkp->nqbp", jw_b, y_n)
    out = np.zeros((n, 3, N_PARAMETERS))
    out[:, :, RIGID_BODY_SLICE] = w_bodies.reshape(n, 3, 70)
    idx = np.arange(3)
    out[:, idx, 70 + idx] = ddq
    out[:, idx, 73 + 2 * idx] = smooth_sign(dq, smoothing_velocity)
    out[:, idx, 74 + 2 * idx] = dq
    return out


def regressor(
    geometry: Geometry,
    q,
    dq,
    ddq,
    config: Configuration | None = None,
    smoothing_velocity: float = 1e-3,
) -> np.ndarray:
    """Inverse-dynamics regressor ``W(q, dq, ddq)``: ``tau = W @ Phi``.

    Parameters
    ----------
    geometry : Geometry
    q, dq, ddq : array_like, shape (3,) or (N, 3)
        Slider positions, velocities, accelerations.
    config : Configuration, optional
        Forward kinematics of ``q`` when already known (saves the solve).
    smoothing_velocity : float
        Regularisation of ``sign(dq)`` in the Coulomb columns (m/s).

    Returns
    -------
    ndarray, shape (N, 3, 79)
        Rows are the three actuators, columns follow :data:`PARAMETER_NAMES`.
    """
    if config is None:
        config = forward_kinematics(geometry, q)
    motion = body_motion(geometry, config, dq, ddq)
    return regressor_from_motion(motion, dq, ddq, geometry.gravity, smoothing_velocity)


def _model_part(w: np.ndarray, phi: np.ndarray) -> np.ndarray:
    return w[..., _MODEL_SLICE] @ phi[_MODEL_SLICE]


def gravity_vector(geometry: Geometry, phi, q, config: Configuration | None = None) -> np.ndarray:
    """``G(q)`` of eq. (7), shape (N, 3)."""
    phi = np.asarray(phi, dtype=float)
    zero = np.zeros_like(np.atleast_2d(q), dtype=float)
    return _model_part(regressor(geometry, q, zero, zero, config), phi)


def mass_matrix(geometry: Geometry, phi, q, config: Configuration | None = None) -> np.ndarray:
    """``M(q)`` of eqs. (8)-(11), shape (N, 3, 3), actuator inertia included."""
    return mass_matrix_from_regressor(mass_matrix_regressor(geometry, q, config), phi)


def mass_matrix_regressor(geometry: Geometry, q, config: Configuration | None = None) -> np.ndarray:
    """The regressor :func:`mass_matrix` evaluates at ``q``, shape (4 N, 3, 79): ``M`` of any parameters from it.

    Rows ``4 k .. 4 k + 2`` are pose ``k`` at rest with a unit acceleration of
    slider 1, 2, 3, row ``4 k + 3`` at rest without one (gravity only), which
    :func:`mass_matrix_from_regressor` subtracts. Several models at the same
    poses share it (:func:`workbench.identification.checks.least_rigid_body_eigenvalue`).
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if config is None:
        config = forward_kinematics(geometry, q)
    n = q.shape[0]
    # stack the three unit accelerations and gravity-only as four batched samples
    qq = np.repeat(q, 4, axis=0)
    ddq = np.tile(np.vstack([np.eye(3), np.zeros(3)]), (n, 1))
    big = Configuration(*(np.repeat(getattr(config, f), 4, axis=0) for f in ("q", "phi", "joints", "centroid", "rotation", "rpy")))
    return regressor(geometry, qq, np.zeros_like(qq), ddq, big)


def mass_matrix_from_regressor(w: np.ndarray, phi) -> np.ndarray:
    """``M`` of parameters ``phi`` at the poses of ``w`` (from :func:`mass_matrix_regressor`), shape (N, 3, 3)."""
    phi = np.asarray(phi, dtype=float)
    tau = _model_part(w, phi).reshape(-1, 4, 3)
    return np.swapaxes(tau[:, :3] - tau[:, 3:], 1, 2)


def coriolis_vector(geometry: Geometry, phi, q, dq, config: Configuration | None = None) -> np.ndarray:
    """``C(q, dq)`` of eq. (12): centrifugal and Coriolis forces, shape (N, 3)."""
    phi = np.asarray(phi, dtype=float)
    if config is None:
        config = forward_kinematics(geometry, q)
    zero = np.zeros_like(config.q)
    with_v = _model_part(regressor(geometry, q, dq, zero, config), phi)
    return with_v - gravity_vector(geometry, phi, q, config)


def friction_force(phi, dq, smoothing_velocity: float = 1e-3) -> np.ndarray:
    """Linear-model friction ``Fc sign(dq) + Fv dq`` with ``phi``'s values, shape (N, 3)."""
    phi = np.asarray(phi, dtype=float)
    dq = np.atleast_2d(np.asarray(dq, dtype=float))
    return phi[73::2] * smooth_sign(dq, smoothing_velocity) + phi[74::2] * dq


def inverse_dynamics(prototype: Prototype, q, dq, ddq, config: Configuration | None = None) -> np.ndarray:
    """Actuator forces of the prototype's true model, with its own friction law.

    ``W(q, dq, ddq) Phi_rigid`` plus :func:`workbench.robot.friction.actuator_friction`
    (linear, Stribeck and revolute friction as the prototype defines them).

    Returns
    -------
    ndarray, shape (N, 3)
    """
    from workbench.robot.friction import actuator_friction

    g = prototype.geometry
    if config is None:
        config = forward_kinematics(g, q)
    motion = body_motion(g, config, dq, ddq)
    w = regressor_from_motion(motion, dq, ddq, g.gravity)
    phi = parameter_vector(prototype, friction=False)
    dq2 = np.broadcast_to(np.atleast_2d(np.asarray(dq, dtype=float)), config.q.shape)
    return _model_part(w, phi) + actuator_friction(prototype, dq2, motion.dphi, motion.jac_phi)
