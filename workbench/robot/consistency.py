"""Self-check of the robot model: the consistency checks of the model, as numbers.

``workbench selfcheck --prototype N`` (:mod:`workbench.cli.selfcheck`) prints them. Each check compares two
independent computations (inverse against forward kinematics, analytical
against finite-difference velocities, actuator power against the rate of the
energy computed from positions only, statics against the total weight).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from workbench.robot import geometry as geo
from workbench.robot.dynamics import gravity_vector, mass_matrix, parameter_vector, regressor
from workbench.robot.kinematics import (
    body_motion,
    forward_kinematics,
    home_configuration,
    inverse_kinematics,
    singularity_measure,
)
from workbench.robot.prototype import Prototype

__all__ = ["SelfCheck", "energy_from_positions", "run_selfcheck"]


@dataclass(frozen=True)
class SelfCheck:
    """Figures of the robot model's self-check (SI units).

    Attributes
    ----------
    prototype : str
    ik_fk_pose_error : float
        Largest platform pose difference, IK then FK over random poses.
    fk_iterations_warm : int
        Largest Newton iteration count along a 1 kHz path, warm-started.
    velocity_fd_error : float
        Largest difference of body velocities against central differences.
    acceleration_fd_error : float
        Largest difference of body accelerations against differences of velocities.
    power_balance_error : float
        Largest ``|dq . tau - dE/dt|`` (W) along a smooth trajectory, no friction.
    peak_power : float
        Largest ``|dq . tau|`` along that trajectory (W).
    weight_error : float
        Largest ``|sum(G(q)) - total weight|`` (N) over random poses.
    total_weight : float
        Weight of the moving bodies (N).
    mass_matrix_min_eig : float
        Smallest eigenvalue of ``M(q)`` over random poses (kg).
    mass_matrix_asymmetry : float
        Largest ``|M - M^T|`` over random poses.
    max_condition : float
        Largest condition number of the constraint matrix over random poses.
    n_poses : int
    """

    prototype: str
    ik_fk_pose_error: float
    fk_iterations_warm: int
    velocity_fd_error: float
    acceleration_fd_error: float
    power_balance_error: float
    peak_power: float
    weight_error: float
    total_weight: float
    mass_matrix_min_eig: float
    mass_matrix_asymmetry: float
    max_condition: float
    n_poses: int

    def lines(self) -> list[str]:
        """The figures as aligned text lines."""
        return [f"{f.name:24s} {getattr(self, f.name)!s:>24}" if not isinstance(getattr(self, f.name), float)
                else f"{f.name:24s} {getattr(self, f.name):24.6g}" for f in fields(self)]


def _smooth_path(t: float):
    a = np.array([0.06, 0.05, 0.07])
    w = np.array([2.3, 3.0, 1.6])
    ph = np.array([0.3, 1.1, 2.0])
    return 0.25 + a * np.sin(w * t + ph), a * w * np.cos(w * t + ph), -a * w**2 * np.sin(w * t + ph)


def _angular_velocity(r_minus, r_plus, h):
    s = ((r_plus - r_minus) / (2 * h)) @ np.swapaxes(0.5 * (r_plus + r_minus), -1, -2)
    return np.stack([s[..., 2, 1] - s[..., 1, 2], s[..., 0, 2] - s[..., 2, 0], s[..., 1, 0] - s[..., 0, 1]], -1) / 2


def energy_from_positions(prototype: Prototype, q_of_t, t: float, h: float = 1e-5) -> float:
    """Kinetic plus potential energy at time ``t``, from body positions only.

    Centre-of-mass and angular velocities come from central differences of
    forward kinematics at ``q(t -+ h)``, independent of the velocity kinematics.
    Includes the actuators' ``1/2 J dq^2``.
    """
    g = prototype.geometry
    bodies = {s: prototype.slider for s in geo.SLIDER_BODIES}
    bodies.update({r: prototype.rod for r in geo.ROD_BODIES})
    bodies[geo.PLATFORM_BODY] = prototype.platform
    om, rm = forward_kinematics(g, q_of_t(t - h)).body_frames(g)
    op, rp = forward_kinematics(g, q_of_t(t + h)).body_frames(g)
    o0, r0 = forward_kinematics(g, q_of_t(t)).body_frames(g)
    w = _angular_velocity(rm, rp, h)
    e = 0.0
    for b, inert in bodies.items():
        c = np.asarray(inert.com)
        vc = ((op[0, b] + rp[0, b] @ c) - (om[0, b] + rm[0, b] @ c)) / (2 * h)
        w_body = r0[0, b].T @ w[0, b]
        e += 0.5 * inert.mass * vc @ vc + 0.5 * w_body @ inert.inertia_matrix @ w_body
        e += inert.mass * g.gravity * (o0[0, b] + r0[0, b] @ c)[2]
    dq = (np.asarray(q_of_t(t + h)) - np.asarray(q_of_t(t - h))) / (2 * h)
    return float(e + 0.5 * np.dot(prototype.J, dq**2))


def run_selfcheck(prototype: Prototype, n_poses: int = 300, seed: int = 0) -> SelfCheck:
    """Run every check on a prototype and return the figures."""
    g = prototype.geometry
    rng = np.random.default_rng(seed)
    z0 = home_configuration(g).centroid[0, 2]
    poses = (z0 + rng.uniform(-0.15, 0.15, n_poses), rng.uniform(-0.25, 0.25, n_poses), rng.uniform(-0.25, 0.25, n_poses))
    ik = inverse_kinematics(g, *poses)
    fk = forward_kinematics(g, ik.q)
    pose_err = float(np.abs(fk.pose - ik.pose).max())

    path = inverse_kinematics(g, z0, np.linspace(0, 0.2, 201), np.linspace(0, -0.15, 201))
    prev, worst_it = forward_kinematics(g, path.q[0]), 0
    for q in path.q[1:]:
        prev = forward_kinematics(g, q, guess=prev)
        worst_it = max(worst_it, prev.iterations)

    h = 1e-5
    v_err = a_err = 0.0
    for t in (0.1, 0.7, 1.9):
        qm, qp = _smooth_path(t - h), _smooth_path(t + h)
        q0 = _smooth_path(t)
        cm, c0, cp = (forward_kinematics(g, s[0]) for s in (qm, q0, qp))
        m0 = body_motion(g, c0, q0[1], q0[2])
        om, rm = cm.body_frames(g)
        op, rp = cp.body_frames(g)
        v_err = max(v_err, np.abs(m0.v - (op - om) / (2 * h)).max(), np.abs(m0.w - _angular_velocity(rm, rp, h)).max())
        mm, mp = body_motion(g, cm, qm[1], qm[2]), body_motion(g, cp, qp[1], qp[2])
        a_err = max(a_err, np.abs(m0.a - (mp.v - mm.v) / (2 * h)).max(), np.abs(m0.alpha - (mp.w - mm.w) / (2 * h)).max())

    phi = parameter_vector(prototype, friction=False)
    H = 1e-3
    p_err = peak = 0.0

    def q_of_t(t):
        return _smooth_path(t)[0]

    for t in np.linspace(0.0, 3.0, 13):
        q, dq, ddq = _smooth_path(t)
        power = float(dq @ (regressor(g, q, dq, ddq)[0] @ phi))
        e = [energy_from_positions(prototype, q_of_t, t + k * H) for k in (-2, -1, 1, 2)]
        rate = (8 * (e[2] - e[1]) - (e[3] - e[0])) / (12 * H)
        p_err, peak = max(p_err, abs(power - rate)), max(peak, abs(power))

    grav = gravity_vector(g, phi, ik.q, ik)
    m = mass_matrix(g, phi, ik.q, ik)
    return SelfCheck(
        prototype=prototype.name,
        ik_fk_pose_error=pose_err,
        fk_iterations_warm=int(worst_it),
        velocity_fd_error=float(v_err),
        acceleration_fd_error=float(a_err),
        power_balance_error=float(p_err),
        peak_power=float(peak),
        weight_error=float(np.abs(grav.sum(axis=1) - prototype.total_weight).max()),
        total_weight=float(prototype.total_weight),
        mass_matrix_min_eig=float(np.linalg.eigvalsh(m).min()),
        mass_matrix_asymmetry=float(np.abs(m - np.swapaxes(m, 1, 2)).max()),
        max_condition=float(singularity_measure(g, ik).max()),
        n_poses=n_poses,
    )
