"""Friction models of the three prototypes as functions of the joint speeds.

Every model returns the friction force (or torque) *along* the motion, that is
the force an actuator must add to keep the motion going; the plant applies it
with the opposite sign.

``sign()`` is regularised near zero speed as the linear ramp
``clip(v / v_eps, -1, 1)`` (:func:`smooth_sign`): exact outside ``|v| < v_eps``,
continuous (so the implicit integrator and Newton see a finite slope
``1/v_eps``) and odd. ``v_eps`` is the prototype file's ``smoothing_velocity``.
"""

from __future__ import annotations

import numpy as np

from workbench.robot.prototype import PrismaticFriction, Prototype, RevoluteFriction

__all__ = [
    "smooth_sign",
    "linear_friction",
    "stribeck_friction",
    "prismatic_friction",
    "revolute_friction",
    "actuator_friction",
]


def smooth_sign(v, v_eps: float) -> np.ndarray:
    """Regularised sign: ``clip(v / v_eps, -1, 1)``."""
    return np.clip(np.asarray(v, dtype=float) / v_eps, -1.0, 1.0)


def linear_friction(dq, Fc, Fv, v_eps: float) -> np.ndarray:
    """Coulomb plus viscous friction ``Fc sign(dq) + Fv dq`` (per joint, broadcasts)."""
    dq = np.asarray(dq, dtype=float)
    return np.asarray(Fc) * smooth_sign(dq, v_eps) + np.asarray(Fv) * dq


def stribeck_friction(dq, Fc, Fv, Fs, vs, ds, v_eps: float) -> np.ndarray:
    """Stribeck friction, eq. (14) with its minus sign restored.

    ``(Fc + (Fs - Fc) exp(-|dq/vs|^ds)) sign(dq) + Fv dq`` for ``|dq| >= v_eps``;
    below ``v_eps`` the dry part ramps linearly to zero from its value at ``v_eps``.
    """
    dq = np.asarray(dq, dtype=float)
    Fc, Fs = np.asarray(Fc), np.asarray(Fs)
    # Inside the regularisation zone |dq| < v_eps the Stribeck level is frozen at
    # its value at |dq| = v_eps, so the dry part is the straight ramp
    # level(v_eps) * dq / v_eps. Outside the zone this is exactly eq. (14). The
    # ramp is the law of Exudyn's ObjectConnectorCoordinateSpringDamperExt
    # (frictionProportionalZone = v_eps), so the plant applies this model exactly.
    speed = np.maximum(np.abs(dq), v_eps)
    level = Fc + (Fs - Fc) * np.exp(-((speed / np.asarray(vs)) ** np.asarray(ds)))
    return level * smooth_sign(dq, v_eps) + np.asarray(Fv) * dq


def prismatic_friction(friction: PrismaticFriction, dq) -> np.ndarray:
    """Friction force at the prismatic joints for the prototype's model, shape of ``dq``."""
    if friction.model == "none":
        return np.zeros_like(np.asarray(dq, dtype=float))
    if friction.model == "linear":
        return linear_friction(dq, friction.Fc, friction.Fv, friction.smoothing_velocity)
    return stribeck_friction(
        dq, friction.Fc, friction.Fv, friction.Fs, friction.vs, friction.ds, friction.smoothing_velocity
    )


def revolute_friction(friction: RevoluteFriction | None, dphi) -> np.ndarray:
    """Coulomb torque ``Fr sign(dphi)`` at the revolute joints (zero when absent)."""
    dphi = np.asarray(dphi, dtype=float)
    if friction is None:
        return np.zeros_like(dphi)
    return np.asarray(friction.Fr) * smooth_sign(dphi, friction.smoothing_velocity)


def actuator_friction(prototype: Prototype, dq, dphi=None, jac_phi=None) -> np.ndarray:
    """All friction of a prototype as forces at the actuators, shape (N, 3).

    The revolute torques enter through the virtual power of the rods' relative
    rotation: ``jac_phi^T Fr sign(dphi)``, with ``dphi = jac_phi dq`` from
    :func:`workbench.robot.kinematics.body_motion`.
    """
    dq = np.atleast_2d(np.asarray(dq, dtype=float))
    tau = prismatic_friction(prototype.friction, dq)
    if prototype.revolute_friction is not None:
        if dphi is None or jac_phi is None:
            raise ValueError("revolute friction needs dphi and jac_phi from body_motion()")
        torque = revolute_friction(prototype.revolute_friction, dphi)
        tau = tau + np.einsum("nlj,nl->nj", jac_phi, torque)
    return tau
