"""The Exudyn multibody model of the 3-PRS: bodies, joints, actuator inertia and friction.

Structure (one Exudyn ``MainSystem``):

* One ``ObjectKinematicTree`` with six links in minimal coordinates
  ``[q1, phi1, q2, phi2, q3, phi3]``: per leg a slider on a ``PrismaticZ`` joint
  (vertical rail through ``rb * u_i``, link frame = the slider frame of
  :mod:`workbench.robot.geometry`) and a rod on a ``RevoluteZ`` joint about
  ``w_i`` (link frame = the rod frame of geometry.py: ``x`` along the rod, ``z``
  along ``w_i``; the joint angle is the revolute angle ``phi_i``). The tree
  carries gravity and the actuator forces (``jointForceVector``) along ``+z``.
* The platform as an ``ObjectRigidBody`` (Euler parameters) in the platform
  frame of geometry.py, joined to the end of each rod (``x = lr``) by an
  ``ObjectJointSpherical``: 13 coordinates, 10 constraints, 3 DOF.
* The actuator equivalent mass ``J``: an ``ObjectGenericODE2`` on the tree's
  node whose constant mass matrix is ``diag(J1, 0, J2, 0, J3, 0)``. It adds
  inertia along each rail and, being no body, no weight.
* Friction: one ``ObjectConnectorCoordinateSpringDamperExt`` per prismatic
  joint (between a ground coordinate and ``q_i``) and, for Prototype 3, per
  revolute joint (on ``phi_i``: the rod's rotation relative to its slider).

Why a kinematic tree instead of seven rigid bodies with prismatic and revolute
joint objects: both build the same mechanism (both were built and gave 3 DOF
without redundant constraints), but the tree has 13 instead of 49 coordinates
and 10 instead of 46 constraints, so a step costs about half as much, and its
joint coordinates are exactly the coordinates the friction laws need. On
rigid bodies the revolute rate is no coordinate, so revolute friction there
needs a Python user function, which costs several times more than the
built-in connector.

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
from dataclasses import dataclass

import numpy as np

from workbench.robot import friction as fr
from workbench.robot import geometry as geo
from workbench.robot.kinematics import Configuration
from workbench.robot.prototype import Prototype

__all__ = ["ExudynModel", "build_model", "connector_friction_parameters", "tree_coordinates"]

_EZ = np.array([0.0, 0.0, 1.0])


@dataclass
class ExudynModel:
    """Handles of one assembled Exudyn model of the 3-PRS.

    Attributes
    ----------
    system_container, mbs
        The Exudyn ``SystemContainer`` and its ``MainSystem``.
    tree : int
        Object index of the kinematic tree (links 0..5: slider1, rod1, ...).
    tree_node : int
        Node index of the tree's six coordinates ``[q1, phi1, q2, phi2, q3, phi3]``.
    platform : int
        Object index of the platform body.
    platform_node : int
        Node index of the platform's rigid-body node.
    link_markers : list of int
        One ``MarkerKinematicTreeRigid`` per tree link at the link frame origin
        (used to read the bodies' motion, not connected to anything).
    friction_connectors : list of int
        Object indices of the friction connectors.
    friction_mechanism : str
        ``"none"``, ``"builtin"`` or ``"python"``.
    """

    system_container: object
    mbs: object
    tree: int
    tree_node: int
    platform: int
    platform_node: int
    link_markers: list
    friction_connectors: list
    friction_mechanism: str


def tree_coordinates(config: Configuration, index: int = 0) -> np.ndarray:
    """Tree coordinates ``[q1, phi1, q2, phi2, q3, phi3]`` of pose ``index`` of a configuration."""
    c = np.empty(6)
    c[0::2] = config.q[index]
    c[1::2] = config.phi[index]
    return c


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


def _friction_laws(prototype: Prototype) -> list[tuple[int, dict | None, object]]:
    """Per friction connector: (tree coordinate, built-in parameters or None, Python law)."""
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

            laws.append((2 * leg, params, law))
    r = prototype.revolute_friction
    if r is not None:
        for leg in range(3):
            params = dict(dynamicFrictionForce=r.Fr[leg], frictionProportionalZone=r.smoothing_velocity)

            def law(v, leg=leg):
                return float(r.Fr[leg] * fr.smooth_sign(v, r.smoothing_velocity))

            laws.append((2 * leg + 1, params, law))
    return laws


def build_model(prototype: Prototype, config: Configuration, force_python_friction: bool = False) -> ExudynModel:
    """Build and assemble the Exudyn model at rest at a configuration.

    Parameters
    ----------
    prototype : Prototype
        Geometry, bodies, actuator inertia and friction.
    config : Configuration
        Initial pose (first pose of the batch), from
        :func:`~workbench.robot.kinematics.forward_kinematics` or
        :func:`~workbench.robot.kinematics.inverse_kinematics`.
    force_python_friction : bool
        Use the Python user function for every friction connector (to measure
        its cost or cross-check the built-in law).

    Returns
    -------
    ExudynModel
    """
    import exudyn as exu
    import exudyn.itemInterface as ei
    from exudyn.rigidBodyUtilities import RigidBodyInertia

    g = prototype.geometry
    origins, rotations = config.body_frames(g)
    origins, rotations = origins[0], rotations[0]
    u, w = geo.radial_axes(), geo.tangential_axes()
    gravity = [0.0, 0.0, -g.gravity]

    sc = exu.SystemContainer()
    mbs = sc.AddSystem()

    joint_types, parents, transforms, offsets, inertias, coms, masses = [], [], [], [], [], [], []
    for leg in range(3):
        joint_types += [exu.JointType.PrismaticZ, exu.JointType.RevoluteZ]
        parents += [-1, 2 * leg]
        # Rod joint frame at phi = 0: x = e_z (vertical rod), y = u_i, z = w_i;
        # the link frame A_i Rz(phi) is then geometry.py's rod frame.
        transforms += [np.eye(3), np.stack([_EZ, u[leg], w[leg]], axis=1)]
        offsets += [g.rb * u[leg], np.zeros(3)]
        inertias += [prototype.slider.inertia_matrix, prototype.rod.inertia_matrix]
        coms += [np.asarray(prototype.slider.com, float), np.asarray(prototype.rod.com, float)]
        masses += [prototype.slider.mass, prototype.rod.mass]
    q_tree = tree_coordinates(config)
    tree_node = mbs.AddNode(ei.NodeGenericODE2(
        referenceCoordinates=[0.0] * 6, initialCoordinates=q_tree.tolist(),
        initialCoordinates_t=[0.0] * 6, numberOfODE2Coordinates=6,
    ))
    tree = mbs.AddObject(ei.ObjectKinematicTree(
        nodeNumber=tree_node, jointTypes=joint_types, linkParents=parents,
        jointTransformations=exu.Matrix3DList(transforms), jointOffsets=exu.Vector3DList(offsets),
        linkInertiasCOM=exu.Matrix3DList(inertias), linkCOMs=exu.Vector3DList(coms), linkMasses=masses,
        baseOffset=[0.0, 0.0, 0.0], gravity=gravity, jointForceVector=[0.0] * 6,
    ))
    mass_j = np.zeros((6, 6))
    for leg in range(3):
        mass_j[2 * leg, 2 * leg] = prototype.J[leg]
    mbs.AddObject(ei.ObjectGenericODE2(nodeNumbers=[tree_node], massMatrix=exu.MatrixContainer(mass_j)))

    p = prototype.platform
    inertia = RigidBodyInertia(mass=p.mass, inertiaTensor=p.inertia_matrix, com=list(p.com), inertiaTensorAtCOM=True)
    pb = geo.PLATFORM_BODY
    platform = mbs.CreateRigidBody(
        inertia=inertia, referencePosition=origins[pb].tolist(), referenceRotationMatrix=rotations[pb],
        gravity=gravity, nodeType=exu.NodeType.RotationEulerParameters,
    )
    platform_node = mbs.GetObject(platform)["nodeNumber"]
    local_joints = geo.platform_joints(g.lm)
    for leg in range(3):
        m_rod = mbs.AddMarker(ei.MarkerKinematicTreeRigid(objectNumber=tree, linkNumber=2 * leg + 1, localPosition=[g.lr, 0.0, 0.0]))
        m_plat = mbs.AddMarker(ei.MarkerBodyPosition(bodyNumber=platform, localPosition=local_joints[leg].tolist()))
        mbs.AddObject(ei.ObjectJointSpherical(markerNumbers=[m_rod, m_plat], constrainedAxes=[1, 1, 1]))
    link_markers = [
        mbs.AddMarker(ei.MarkerKinematicTreeRigid(objectNumber=tree, linkNumber=k, localPosition=[0.0, 0.0, 0.0]))
        for k in range(6)
    ]

    connectors = []
    mechanism = "none"
    laws = _friction_laws(prototype)
    if laws:
        ground = mbs.AddNode(ei.NodePointGround())
        m_ground = mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))
        mechanisms = set()
        for coordinate, params, law in laws:
            m_coord = mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=tree_node, coordinate=coordinate))
            if params is None or force_python_friction:
                def user(mbs_, t, item, disp, vel, *args, law=law):
                    return law(vel)

                obj = ei.ObjectConnectorCoordinateSpringDamperExt(markerNumbers=[m_ground, m_coord], springForceUserFunction=user)
                mechanisms.add("python")
            else:
                obj = ei.ObjectConnectorCoordinateSpringDamperExt(markerNumbers=[m_ground, m_coord], **params)
                mechanisms.add("builtin")
            checks = exu.special.exceptions.parameterRangeChecks
            exu.special.exceptions.parameterRangeChecks = False  # fso < 0 when Fs < Fc, see module docstring
            try:
                connectors.append(mbs.AddObject(obj))
            finally:
                exu.special.exceptions.parameterRangeChecks = checks
        mechanism = "python" if "python" in mechanisms else "builtin"
    mbs.Assemble()
    return ExudynModel(sc, mbs, tree, tree_node, platform, platform_node, link_markers, connectors, mechanism)
