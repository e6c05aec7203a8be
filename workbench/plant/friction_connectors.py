"""Friction in the Exudyn model: the robot's friction laws as Exudyn connectors, built-in where they can be.

One ``ObjectConnectorCoordinateSpringDamperExt`` per prismatic joint
(between a ground coordinate and the rod node's ``z``) and, for Prototype 3,
per revolute joint (on the turning angle; the slider does not rotate, so that
angle's rate is the relative rate ``dphi_i``, and the law being odd, the sign
of leg 3's angle does not matter).

Why the built-in friction connector: with ``frictionProportionalZone = v_eps``
its law (Exudyn docs, CoordinateSpringDamperExt, "CASE 1") is, with
``fd, fso, fv, v_exp`` its parameters,

    |v| <= v_eps:  (fd + fso) v / v_eps
    |v| >  v_eps:  sign(v) (fd + fso exp(-(|v| - v_eps) / v_exp) + fv (|v| - v_eps))

and with ``fd = Fc + Fv v_eps``, ``fso = (Fs - Fc) exp(-v_eps / vs)``,
``v_exp = vs``, ``fv = Fv`` this is exactly :mod:`workbench.robot.friction`
(linear model: ``Fs = Fc``; Coulomb torque: ``Fv = 0``) for a Stribeck
exponent ``ds = 1``, the value of every paper prototype. It is evaluated in
C++ with an analytic Jacobian. ``fso`` is negative when ``Fs < Fc`` (as in
Table IV); Exudyn's parameter range check refuses that although the formula
holds for any sign, so the check is switched off while that connector is
added. For ``ds != 1`` the law has no built-in equivalent and the same
connector gets a Python ``springForceUserFunction`` that calls friction.py.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from workbench.robot import friction as fr
from workbench.robot.prototype import Prototype

__all__ = ["connector_friction_parameters", "FrictionLaw", "friction_laws", "FrictionConnectors",
           "add_friction_connectors"]


def connector_friction_parameters(Fc: float, Fv: float, Fs: float, vs: float, v_eps: float) -> dict:
    """Parameters of ``CoordinateSpringDamperExt`` that reproduce friction.py's law (``ds = 1``).

    Parameters
    ----------
    Fc, Fv, Fs, vs : float
        Coulomb level, viscous coefficient, zero-speed level and Stribeck
        velocity of :func:`workbench.robot.friction.stribeck_friction`; pass
        ``Fs = Fc`` (and any ``vs > 0``) for the linear model.
    v_eps : float
        Regularisation velocity (``smoothing_velocity``).

    Returns
    -------
    dict
        Keyword arguments for ``ObjectConnectorCoordinateSpringDamperExt``.
    """
    return dict(
        dynamicFrictionForce=Fc + Fv * v_eps,
        staticFrictionOffsetForce=(Fs - Fc) * math.exp(-v_eps / vs),
        exponentialDecayStatic=vs,
        viscousFrictionFactor=Fv,
        frictionProportionalZone=v_eps,
    )


@dataclass(frozen=True)
class FrictionLaw:
    """The friction of one joint, as the model applies it.

    Attributes
    ----------
    leg : int
        0, 1 or 2.
    joint : str
        ``"prismatic"`` or ``"revolute"``.
    parameters : dict or None
        Keyword arguments of the built-in connector law
        (:func:`connector_friction_parameters`), None when it has no built-in form.
    law : callable
        ``law(v) -> float``: the force (N) or torque (N m) at the joint rate ``v``,
        from :mod:`workbench.robot.friction`.
    """

    leg: int
    joint: str
    parameters: dict | None
    law: Callable[[float], float]


def friction_laws(prototype: Prototype) -> list[FrictionLaw]:
    """The friction laws of a prototype's joints, prismatic ones first, in leg order (none without friction)."""
    laws = []
    f = prototype.friction
    if f.model != "none":
        for leg in range(3):
            if f.model == "linear":
                Fs, vs, ds = f.Fc[leg], 1.0, 1.0
            else:
                Fs, vs, ds = f.Fs[leg], f.vs[leg], f.ds[leg]
            params = connector_friction_parameters(f.Fc[leg], f.Fv[leg], Fs, vs, f.smoothing_velocity) if ds == 1.0 else None

            def law(v, leg=leg):
                return float(fr.prismatic_friction(f, np.array([v if i == leg else 0.0 for i in range(3)]))[leg])

            laws.append(FrictionLaw(leg, "prismatic", params, law))
    r = prototype.revolute_friction
    if r is not None:
        for leg in range(3):
            params = dict(dynamicFrictionForce=r.Fr[leg], frictionProportionalZone=r.smoothing_velocity)

            def law(v, leg=leg):
                return float(fr.revolute_coulomb(v, r.Fr[leg], r.smoothing_velocity))

            laws.append(FrictionLaw(leg, "revolute", params, law))
    return laws


@dataclass(frozen=True)
class FrictionConnectors:
    """The friction connectors added to a model.

    Attributes
    ----------
    objects : list of int
        Object index of each connector.
    coordinates : list of (int, int)
        Per connector, the leg and the rod node's coordinate it acts on (2: ``q_i``,
        else the turning angle).
    mechanism : str
        ``"none"``, ``"builtin"`` (C++ laws only) or ``"python"`` (any Python user function).
    """

    objects: list
    coordinates: list
    mechanism: str


def add_friction_connectors(mbs, prototype: Prototype, ground_marker: int, rod_nodes: list, angle_index: list,
                            force_python: bool = False) -> FrictionConnectors:
    """Add one friction connector per joint with friction, between the ground and the rod nodes.

    Parameters
    ----------
    mbs
        The Exudyn ``MainSystem`` (not yet assembled).
    prototype : Prototype
        Whose friction to apply.
    ground_marker : int
        A ``MarkerNodeCoordinate`` on the ground node.
    rod_nodes : list of int
        Each leg's rod node.
    angle_index : list of int
        Per leg, the rod node's coordinate that turns about the revolute axis.
    force_python : bool
        Use the Python user function for every connector, not only those
        without a built-in law.

    Returns
    -------
    FrictionConnectors
    """
    import exudyn as exu
    import exudyn.itemInterface as ei

    connectors, coords = [], []
    mechanism = "none"
    laws = friction_laws(prototype)
    if laws:
        mechanisms = set()
        for entry in laws:
            leg = entry.leg
            coordinate = 2 if entry.joint == "prismatic" else angle_index[leg]
            m_coord = mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=rod_nodes[leg], coordinate=coordinate))
            if entry.parameters is None or force_python:
                def user(mbs_, t, item, disp, vel, *args, law=entry.law):
                    return law(vel)

                obj = ei.ObjectConnectorCoordinateSpringDamperExt(markerNumbers=[ground_marker, m_coord],
                                                                  springForceUserFunction=user)
                mechanisms.add("python")
            else:
                obj = ei.ObjectConnectorCoordinateSpringDamperExt(markerNumbers=[ground_marker, m_coord],
                                                                  **entry.parameters)
                mechanisms.add("builtin")
            checks = exu.special.exceptions.parameterRangeChecks
            exu.special.exceptions.parameterRangeChecks = False  # fso < 0 when Fs < Fc, see module docstring
            try:
                connectors.append(mbs.AddObject(obj))
            finally:
                exu.special.exceptions.parameterRangeChecks = checks
            coords.append((leg, coordinate))
        mechanism = "python" if "python" in mechanisms else "builtin"
    return FrictionConnectors(connectors, coords, mechanism)
