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

from workbench.robot.numbers import NUMPY
from workbench.robot.prototype import PrismaticFriction, Prototype, RevoluteFriction

__all__ = [
    "smooth_sign",
    "linear_friction",
    "stribeck_friction",
    "revolute_coulomb",
    "prismatic_friction",
    "revolute_friction",
    "actuator_friction",
    "compensation_forces",
]


def _numbers(ops, *values):
    """``values`` as float arrays for numpy, unchanged for the scalar number types."""
    return tuple(np.asarray(v, dtype=float) for v in values) if ops is NUMPY else values


def smooth_sign(v, v_eps: float, ops=NUMPY):
    """Regularised sign: ``clip(v / v_eps, -1, 1)``."""
    (v,) = _numbers(ops, v)
    return ops.clip1(v / v_eps)


def linear_friction(dq, Fc, Fv, v_eps: float, ops=NUMPY):
    """Coulomb plus viscous friction ``Fc sign(dq) + Fv dq`` (per joint, broadcasts)."""
    dq, Fc, Fv = _numbers(ops, dq, Fc, Fv)
    return Fc * smooth_sign(dq, v_eps, ops) + Fv * dq


def stribeck_friction(dq, Fc, Fv, Fs, vs, ds, v_eps: float, ops=NUMPY):
    """Stribeck friction, eq. (14) with its minus sign restored.

    ``(Fc + (Fs - Fc) exp(-|dq/vs|^ds)) sign(dq) + Fv dq`` for ``|dq| >= v_eps``;
    below ``v_eps`` the dry part ramps linearly to zero from its value at ``v_eps``.
    """
    dq, Fc, Fv, Fs, vs, ds = _numbers(ops, dq, Fc, Fv, Fs, vs, ds)
    # Inside the regularisation zone |dq| < v_eps the Stribeck level is frozen at
    # its value at |dq| = v_eps, so the dry part is the straight ramp
    # level(v_eps) * dq / v_eps. Outside the zone this is exactly eq. (14). The
    # ramp is the law of Exudyn's ObjectConnectorCoordinateSpringDamperExt
    # (frictionProportionalZone = v_eps), so the plant applies this model exactly.
    speed = ops.max(ops.abs(dq), v_eps)
    level = Fc + (Fs - Fc) * ops.exp(-ops.pow(speed / vs, ds))
    return level * smooth_sign(dq, v_eps, ops) + Fv * dq


def revolute_coulomb(dphi, Fr, v_eps: float, ops=NUMPY):
    """Coulomb torque ``Fr sign(dphi)`` of a revolute joint."""
    dphi, Fr = _numbers(ops, dphi, Fr)
    return Fr * smooth_sign(dphi, v_eps, ops)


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
    if friction is None:
        return np.zeros_like(np.asarray(dphi, dtype=float))
    return revolute_coulomb(dphi, friction.Fr, friction.smoothing_velocity)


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


def compensation_forces(prototype: Prototype, dq, jac_phi, ops) -> list:
    """The prototype's friction at the actuators for one sample, on a scalar number type.

    The prismatic law per joint, then each rod's revolute torque
    ``Fr sign(dphi_r)``, ``dphi_r = jac_phi[r] . dq``, added through
    ``jac_phi[r][m]`` (the virtual power of the rod's rotation), rod by rod.

    Parameters
    ----------
    prototype : Prototype
    dq : sequence of 3
        Slider velocities.
    jac_phi : 3 x 3 nested sequence or None
        ``d phi / d q`` (rows the rods); needed with revolute friction.
    ops : namespace
        :data:`workbench.robot.numbers.FLOAT` or a tracer's tape.
    """
    f = prototype.friction
    eps = f.smoothing_velocity
    out = [0.0, 0.0, 0.0]
    if f.model == "linear":
        out = [linear_friction(dq[i], f.Fc[i], f.Fv[i], eps, ops) for i in range(3)]
    elif f.model == "stribeck":
        out = [stribeck_friction(dq[i], f.Fc[i], f.Fv[i], f.Fs[i], f.vs[i], f.ds[i], eps, ops) for i in range(3)]
    r = prototype.revolute_friction
    if r is not None:
        for k in range(3):
            j = jac_phi[k]
            torque = revolute_coulomb(j[0] * dq[0] + j[1] * dq[1] + j[2] * dq[2], r.Fr[k], r.smoothing_velocity, ops)
            out = [out[m] + j[m] * torque for m in range(3)]
    return out
