"""The rig's options in the Exudyn model: the elastic transmission and the friction ripple.

Both are off for Prototypes 1-3 (:mod:`workbench.robot.rig`), whose model is
then unchanged object for object (:func:`~workbench.plant.multibody.build_model`).

* An elastic transmission: ``J`` leaves the rod nodes' point mass and becomes
  a motor side of its own, one ``NodeGenericODE2`` of three coordinates
  ``x_m,i`` (the motor angle as slider-equivalent travel) with the constant
  mass matrix ``diag(J)`` and no weight, in an ``ObjectGenericODE2`` whose
  force vector carries the actuator forces; per leg an
  ``ObjectConnectorCoordinateSpringDamper`` (built-in, C++) of the ball
  screw's axial stiffness and damping joins ``x_m,i`` to ``q_i``. 27
  coordinates, 21 constraints, 6 DOF. The springs start preloaded by the
  static forces (see :meth:`workbench.plant.Plant.reset`).
* A friction ripple at the screw pitch on the motor-side position (on
  ``q_i`` when the transmission is rigid): Exudyn has no position-dependent
  friction law, so one Python force function of an ``ObjectGenericODE2``
  evaluates the three legs at once (its cost per step: bench/plant.py --rig).
* The payload is not a plant option: :meth:`workbench.robot.rig.Rig.plant_prototype`
  merges it into the platform's mass, centre of mass and inertia (a rigid
  attachment, exactly, at no cost).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from workbench.robot.kinematics import Configuration
from workbench.robot.prototype import Prototype
from workbench.robot.rig import Ripple, Transmission

__all__ = ["MOTOR_FORCE_SLOTS", "MotorSide", "add_elastic_transmission", "RippleForce", "add_ripple"]

#: Where the actuator forces sit in the force vector of the motor side's ``ObjectGenericODE2``.
MOTOR_FORCE_SLOTS = (0, 1, 2)


@dataclass(frozen=True)
class MotorSide:
    """The elastic transmission's objects in the model.

    Attributes
    ----------
    node : int
        The ``NodeGenericODE2`` of the three motor-side coordinates ``x_m,i``.
    actuator_forces : int
        Its ``ObjectGenericODE2`` (mass ``diag(J)``), whose force vector
        carries the actuator forces at :data:`MOTOR_FORCE_SLOTS`.
    springs : tuple of int
        The ``ObjectConnectorCoordinateSpringDamper`` of each leg.
    """

    node: int
    actuator_forces: int
    springs: tuple


def add_elastic_transmission(mbs, prototype: Prototype, config: Configuration, transmission: Transmission,
                             preload, rod_nodes: list) -> MotorSide:
    """Add the motor side and the screws' springs and dampers that join it to the sliders.

    Parameters
    ----------
    mbs
        The Exudyn ``MainSystem`` (not yet assembled).
    prototype : Prototype
        Its ``J`` is the motor side's mass (no weight: ``J`` is inertia).
    config : Configuration
        The initial pose.
    transmission : Transmission
        The screws' axial stiffness and damping.
    preload : array_like, shape (3,) or None
        The springs' initial forces (N): ``x_m,i = q_i + preload_i / stiffness``
        at rest. None: zero.
    rod_nodes : list of int
        Each leg's rod node (its coordinate 2 is ``q_i``).

    Returns
    -------
    MotorSide
    """
    import exudyn.itemInterface as ei

    k = float(transmission.stiffness)
    pre = np.zeros(3) if preload is None else np.asarray(preload, dtype=float).reshape(3)
    xm0 = [float(config.q[0, leg] + pre[leg] / k) for leg in range(3)]
    motor_node = mbs.AddNode(ei.NodeGenericODE2(referenceCoordinates=[0.0] * 3, initialCoordinates=xm0,
                                                 initialCoordinates_t=[0.0] * 3, numberOfODE2Coordinates=3))
    actuator_forces = mbs.AddObject(ei.ObjectGenericODE2(
        nodeNumbers=[motor_node], massMatrix=np.diag(np.asarray(prototype.J, dtype=float)),
        forceVector=[0.0] * 3))
    springs = []
    for leg in range(3):
        m_motor = mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=motor_node, coordinate=leg))
        m_slider = mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=rod_nodes[leg], coordinate=2))
        springs.append(mbs.AddObject(ei.ObjectConnectorCoordinateSpringDamper(
            markerNumbers=[m_motor, m_slider], stiffness=k, damping=float(transmission.damping))))
    return MotorSide(motor_node, actuator_forces, tuple(springs))


@dataclass(frozen=True)
class RippleForce:
    """The friction ripple's object in the model and its force function.

    Attributes
    ----------
    object : int
        The ``ObjectGenericODE2`` whose Python force function applies the ripple.
    function : callable
        That function, ``f(mbs, t, item, q, q_t) -> generalized forces``.
    """

    object: int
    function: Callable


def add_ripple(mbs, ripple: Ripple, nodes: list, slots: tuple) -> RippleForce:
    """Add the friction ripple (:func:`workbench.robot.rig.ripple_force`) as one ``ObjectGenericODE2`` force function.

    There is no built-in position-dependent friction in Exudyn; one Python
    function for the three legs (entries ``slots`` of the nodes' coordinates)
    costs one call per residual evaluation. Its Jacobian is Exudyn's numerical
    one (the function is smooth but for the ``sign`` ramp).

    Parameters
    ----------
    mbs
        The Exudyn ``MainSystem`` (not yet assembled).
    ripple : Ripple
        Amplitudes, phases, period and smoothing velocity.
    nodes : list of int
        The motor-side node, or the three rod nodes when the transmission is rigid.
    slots : tuple of int
        Where ``x_m,i`` (or ``q_i``) sit in those nodes' coordinates.

    Returns
    -------
    RippleForce
    """
    import exudyn.itemInterface as ei

    n = 6 * len(nodes) if len(nodes) > 1 else 3
    i1, i2, i3 = slots
    a1, a2, a3 = (float(a) for a in ripple.amplitude)
    p1, p2, p3 = (float(p) for p in ripple.phase)
    w = 2.0 * math.pi / ripple.period
    v_eps = ripple.smoothing_velocity
    sin = math.sin
    zero = [0.0] * n

    def clip(v):
        s = v / v_eps
        return 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)

    def force(mbs_, t, item, q, q_t):
        # the same law as rig.ripple_force, as scalar code (this runs in the Newton loop);
        # a generalized force: minus the friction along the motion
        f = list(zero)
        f[i1] = -a1 * sin(w * q[i1] + p1) * clip(q_t[i1])
        f[i2] = -a2 * sin(w * q[i2] + p2) * clip(q_t[i2])
        f[i3] = -a3 * sin(w * q[i3] + p3) * clip(q_t[i3])
        return f

    return RippleForce(mbs.AddObject(ei.ObjectGenericODE2(nodeNumbers=nodes, forceUserFunction=force)), force)
