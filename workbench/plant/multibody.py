"""The Exudyn multibody model of the 3-PRS: bodies, joints, actuator inertia and friction.

Structure (one Exudyn ``MainSystem``, 24 coordinates, 21 constraint equations, 3 DOF):

* Each rod (with its slider) as an ``ObjectRigidBody`` on a ``NodeRigidBodyRxyz``
  (Tait-Bryan angles ``Rx(a) Ry(b) Rz(c)``, 6 coordinates), its node at the
  revolute joint ``B_i``. Four of its coordinates are fixed to the ground by
  one linear ``ObjectConnectorCoordinateVector`` per rod (``x, y``: the rail;
  the two angles that do not turn about the revolute axis ``w_i``). What is
  left is the node's ``z`` coordinate, which *is* the slider position
  ``q_i``, and one angle that *is* (up to a sign) the revolute angle
  ``phi_i``: the node frame is chosen per leg so that one Tait-Bryan angle
  rotates about ``w_i`` (legs 1, 2: ``a = 90 deg``, ``b = atan2(w_x, -w_y)``,
  turning ``c``; leg 3, whose axis is ``-x`` and would put ``b`` at the
  singular -90 deg: ``R0 = I``, turning ``a = -phi``). The rod's inertia and
  centre of mass of Table III are transformed from geometry.py's rod frame
  into that node frame.
* The sliders only translate, with the rod's node: their mass ``m_s`` plus
  the actuator's equivalent mass ``J`` are a point mass at the node, added to
  the rod body's inertia (a point mass at the reference point adds no
  rotational inertia about it; what it adds along ``x, y`` only changes the
  rail's reaction forces). Gravity acts on the whole body, as its weight
  at its centre of mass (``LoadForceVector``). ``+J g`` (``J`` is
  inertia, not weight) plus the actuator force acts on each ``q_i``: all
  three as the force vector of one ``ObjectGenericODE2`` on the rod nodes
  (no mass, stiffness or damping of its own), so that a step sets the three
  forces with one parameter write instead of one per leg.
* The platform as an ``ObjectRigidBody`` (Tait-Bryan node; singular only at
  a pitch of 90 deg, far outside the workspace) with axes those of the
  platform frame of geometry.py and its node at the centre of mass, so that
  its weight is a constant ``LoadCoordinate`` on the node's ``z``; joined to
  the end of each rod by an ``ObjectJointSpherical``.
* Friction: one connector per joint with friction, built-in C++ laws where
  they exist (:mod:`workbench.plant.friction_connectors`).

The rig's options, an elastic transmission and a friction ripple, are added
by :mod:`workbench.plant.transmission`; off (Prototypes 1-3), the model is unchanged
object for object.

Why this formulation: the same mechanism was first built as one
``ObjectKinematicTree`` (minimal leg coordinates) plus the platform, which
has fewer coordinates (13) but whose markers and joint-reaction terms are
costly to evaluate: most of a step went to the solver's Jacobian, joint
reactions and constraint equations. Rigid bodies with coordinate
constraints, whose Jacobians Exudyn evaluates analytically and cheaply,
cost about half of that per step for the same physics (the
cross-check tests are unchanged). Then (same physics, identical results to
the last digit printed): the twelve scalar ``ObjectConnectorCoordinate``
constraints became three ``ObjectConnectorCoordinateVector`` (fewer objects
to visit per Newton iteration: reaction forces and constraint equations
~20 % cheaper), and the sliders' ``ObjectGenericODE2`` (a dense 18 x 18
constant mass matrix added in every iteration) became the point masses
above; together ~10 % of the solver's time per step. Seven rigid bodies
with prismatic and revolute joint objects (49 coordinates, 46 constraints)
also work but leave no coordinate equal to the revolute rate, so revolute
friction would need a Python user function.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.plant.friction_connectors import add_friction_connectors
from workbench.plant.transmission import MOTOR_FORCE_SLOTS, add_elastic_transmission, add_ripple
from workbench.robot import geometry as geo
from workbench.robot.kinematics import Configuration
from workbench.robot.prototype import Prototype

__all__ = ["ExudynModel", "build_model", "rod_node_frames"]

#: Where the actuator forces sit in the force vector of the rigid model's actuator object
#: (``q_i`` of each rod node: entries 2, 8, 14 of 18).
_RIGID_FORCE_SLOTS = (2, 8, 14)

_EZ = np.array([0.0, 0.0, 1.0])


@dataclass
class ExudynModel:
    """Handles of one assembled Exudyn model of the 3-PRS.

    Attributes
    ----------
    system_container, mbs
        The Exudyn ``SystemContainer`` and its ``MainSystem``.
    rod_nodes : list of int
        Node index of each leg's rod (``NodeRigidBodyRxyz`` at ``B_i``).
    rod_offsets : list of int
        Index of each rod node's first coordinate in the system's ODE2 vector;
        ``q_i`` is at ``offset + 2``, the turning angle at ``offset + angle_index``.
    angle_index : list of int
        Per leg, which node coordinate turns about ``w_i`` (3: ``a``, 5: ``c``).
    angle_sign : list of float
        ``phi_i = angle_sign * (angle - angle at reference)``.
    angle_reference : list of float
        The turning angle's reference value (``phi_i = 0``).
    rod_frame_offsets : ndarray, shape (3, 3, 3)
        ``C_i``: geometry.py's rod frame is ``R_node C_i``.
    rods : list of int
        Object indices of the rod bodies.
    actuator_forces : int
        Object index of the ``ObjectGenericODE2`` on the three rod nodes
        whose ``forceVector`` (18 entries, 6 per node) carries
        ``load_offsets[i] + tau_i`` at ``q_i`` (entries 2, 8, 14) and zeros
        elsewhere.
    load_offsets : list of float
        ``J_i g``: the weight the point mass ``J_i`` must not have.
    platform : int
        Object index of the platform body.
    platform_node : int
        Node index of the platform's rigid-body node (Tait-Bryan), at the
        platform's centre of mass.
    platform_com : ndarray, shape (3,)
        Where that node sits in geometry.py's platform frame: the frame's
        origin is at ``node position - R com``.
    platform_offset : int
        Index of the platform node's first coordinate in the ODE2 vector.
    friction_connectors : list of int
        Object indices of the friction connectors.
    friction_coordinates : list of int
        ODE2 index of the coordinate each friction connector acts on.
    friction_mechanism : str
        ``"none"``, ``"builtin"`` or ``"python"``.
    force_slots : tuple of int
        Entries of ``actuator_forces``' force vector that carry ``load_offsets[i] + tau_i``.
    motor_node, motor_offset : int or None
        With an elastic transmission: the ``NodeGenericODE2`` of the three
        motor-side coordinates ``x_m,i`` (slider-equivalent travel, m) and its
        first ODE2 index; ``actuator_forces`` is then the motor side's
        ``ObjectGenericODE2`` (mass ``diag(J)``, force vector ``tau``,
        ``force_slots = (0, 1, 2)``) and ``load_offsets`` are zero.
    springs : tuple of int
        The transmission's ``ObjectConnectorCoordinateSpringDamper`` per leg.
    ripple_object : int or None
        The ``ObjectGenericODE2`` whose Python force function applies the
        friction ripple on the motor-side coordinates (the rod nodes' ``q_i``
        when the transmission is rigid).
    ripple_function : callable or None
        That function, ``f(mbs, t, item, q, q_t) -> generalized forces``.
    """

    system_container: object
    mbs: object
    rod_nodes: list
    rod_offsets: list
    angle_index: list
    angle_sign: list
    angle_reference: list
    rod_frame_offsets: np.ndarray
    rods: list
    actuator_forces: int
    load_offsets: list
    platform: int
    platform_node: int
    platform_com: np.ndarray
    platform_offset: int
    friction_connectors: list
    friction_coordinates: list
    friction_mechanism: str
    force_slots: tuple = _RIGID_FORCE_SLOTS
    motor_node: int | None = None
    motor_offset: int | None = None
    springs: tuple = ()
    ripple_object: int | None = None
    ripple_function: object = None


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(b: float) -> np.ndarray:
    c, s = math.cos(b), math.sin(b)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rod_node_frames() -> list[tuple[np.ndarray, int, float]]:
    """Per leg: the rod node's frame at ``phi = 0`` as Tait-Bryan angles, the turning angle and its sign.

    Returns
    -------
    list of (angles0, index, sign)
        ``angles0`` (3,) are ``a, b, c`` of the node frame ``R0`` at ``phi = 0``;
        varying node coordinate ``index`` (3 = ``a``, 5 = ``c``) by ``sign * phi``
        rotates the node about ``w_i`` by ``phi``.
    """
    frames = []
    for w in geo.tangential_axes():
        if abs(w[0]) > 0.9:
            # Axis along +-x: R = Rx(a) with R0 = I turns about x; a = w_x * phi.
            frames.append((np.zeros(3), 3, float(np.sign(w[0]))))
        else:
            # R = Rx(90deg) Ry(b0) Rz(c) turns about Rx(90deg) Ry(b0) e_z = (sin b0, -cos b0, 0) = w.
            frames.append((np.array([0.5 * math.pi, math.atan2(w[0], -w[1]), 0.0]), 5, 1.0))
    return frames


def build_model(prototype: Prototype, config: Configuration, force_python_friction: bool = False,
                transmission=None, ripple=None, preload=None) -> ExudynModel:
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
    transmission : workbench.robot.rig.Transmission, optional
        Make the transmission elastic: ``J`` becomes a motor-side coordinate
        per leg (``x_m,i``, slider-equivalent travel) joined to ``q_i`` by an
        ``ObjectConnectorCoordinateSpringDamper`` of the transmission's
        stiffness and damping; the actuator force acts on ``x_m,i``. Without
        it (the default) the model is exactly that of Prototypes 1-3.
    ripple : workbench.robot.rig.Ripple, optional
        Friction ripple on the motor-side position (``q_i`` when rigid).
    preload : array_like, shape (3,), optional
        With a transmission: the springs' initial forces (N), so that the
        model starts at rest in equilibrium under these actuator forces
        (``x_m,i = q_i + preload_i / stiffness``). Default zero.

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
    u = geo.radial_axes()
    gravity = [0.0, 0.0, -g.gravity]

    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    ground = mbs.AddNode(ei.NodePointGround())
    m_ground = mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))

    refs = []
    rod_nodes, rods, angle_index, angle_sign, angle_ref, offsets_c = [], [], [], [], [], []
    rb = prototype.rod
    for leg, (angles0, index, sign) in enumerate(rod_node_frames()):
        r0 = _rx(angles0[0]) @ _ry(angles0[1])  # c0 = 0
        # geometry.py's rod frame at phi = 0 (vertical rod): x = e_z, y = u_i, z = w_i.
        rod0 = np.stack([_EZ, u[leg], geo.tangential_axes()[leg]], axis=1)
        c = r0.T @ rod0
        ref = [float(g.rb * u[leg][0]), float(g.rb * u[leg][1]), 0.0, *angles0.tolist()]
        init = [0.0, 0.0, float(config.q[0, leg]), 0.0, 0.0, 0.0]
        init[index] = sign * float(config.phi[0, leg])
        node = mbs.AddNode(ei.NodeRigidBodyRxyz(referenceCoordinates=ref, initialCoordinates=init,
                                                 initialVelocities=[0.0] * 6))
        rod_inertia = RigidBodyInertia(mass=rb.mass, inertiaTensor=c @ rb.inertia_matrix @ c.T,
                                       com=(c @ np.asarray(rb.com, float)).tolist(), inertiaTensorAtCOM=True)
        # The slider and the actuator's equivalent mass J as a point mass at the
        # node (they translate with it and do not rotate): no inertia about it.
        # With an elastic transmission J is a body of its own on the motor side (below).
        slider_mass = prototype.slider.mass + (0.0 if transmission is not None else prototype.J[leg])
        slider_point = RigidBodyInertia(mass=slider_mass, inertiaTensor=np.zeros((3, 3)),
                                        com=[0.0, 0.0, 0.0])
        inertia = rod_inertia + slider_point
        body = mbs.AddObject(ei.ObjectRigidBody(
            nodeNumber=node, mass=inertia.mass, inertia=inertia.GetInertia6D(),
            centerOfMass=inertia.com))
        # Gravity as one force at the centre of mass (the same generalized force
        # as a LoadMassProportional, about a third cheaper per evaluation).
        m_com = mbs.AddMarker(ei.MarkerBodyPosition(bodyNumber=body, localPosition=list(inertia.com)))
        mbs.AddLoad(ei.LoadForceVector(markerNumber=m_com, loadVector=[inertia.mass * a for a in gravity]))
        rod_nodes.append(node)
        refs.extend(ref)
        rods.append(body)
        angle_index.append(index)
        angle_sign.append(sign)
        angle_ref.append(float(ref[index]))
        offsets_c.append(c)

    motor_node = None
    springs = ()
    if transmission is None:
        # J's weight taken off again (J is inertia, not weight), at the node where its
        # point mass sits, and the actuator forces, on each q_i: one generalized force
        # vector on the three rod nodes (entries 2, 8, 14), written once per step.
        load_offsets = [float(prototype.J[leg] * g.gravity) for leg in range(3)]
        forces = np.zeros(18)
        forces[list(_RIGID_FORCE_SLOTS)] = load_offsets
        actuator_forces = mbs.AddObject(ei.ObjectGenericODE2(nodeNumbers=rod_nodes, forceVector=forces.tolist()))
        force_slots = _RIGID_FORCE_SLOTS
    else:
        # The motor side: one generic node with the three x_m,i, the actuator forces as
        # its force vector, and per leg the screw's spring and damper (workbench.plant.transmission).
        motor = add_elastic_transmission(mbs, prototype, config, transmission, preload, rod_nodes)
        motor_node, actuator_forces, springs = motor.node, motor.actuator_forces, motor.springs
        load_offsets = [0.0, 0.0, 0.0]
        force_slots = MOTOR_FORCE_SLOTS
    ripple_object = ripple_function = None
    if ripple is not None:
        added = add_ripple(mbs, ripple, [motor_node] if motor_node is not None else rod_nodes, force_slots)
        ripple_object, ripple_function = added.object, added.function
    # The rails and revolute axes: per rod, one linear constraint object fixing the
    # node's x, y and the two angles that do not turn (c = -X q_node - offset = 0;
    # the marker's coordinates include the reference values).
    m_ground_all = mbs.AddMarker(ei.MarkerNodeCoordinates(nodeNumber=ground))
    for leg in range(3):
        fixed = [k for k in (0, 1, 3, 4, 5) if k != angle_index[leg]]
        selection = np.zeros((len(fixed), 6))
        selection[np.arange(len(fixed)), fixed] = 1.0
        m_node = mbs.AddMarker(ei.MarkerNodeCoordinates(nodeNumber=rod_nodes[leg]))
        mbs.AddObject(ei.ObjectConnectorCoordinateVector(
            markerNumbers=[m_node, m_ground_all], scalingMarker0=selection,
            scalingMarker1=np.zeros((len(fixed), 0)), offset=-(selection @ np.asarray(refs[6 * leg:6 * leg + 6]))))

    # The platform's node at its centre of mass: its mass matrix has no coupling
    # between translation and rotation, and its weight is a constant force on the
    # node's z coordinate (a LoadCoordinate, the cheapest load).
    p = prototype.platform
    com = np.asarray(p.com, dtype=float)
    inertia = RigidBodyInertia(mass=p.mass, inertiaTensor=p.inertia_matrix, com=[0.0, 0.0, 0.0], inertiaTensorAtCOM=True)
    pb = geo.PLATFORM_BODY
    platform = mbs.CreateRigidBody(
        inertia=inertia, referencePosition=(origins[pb] + rotations[pb] @ com).tolist(),
        referenceRotationMatrix=rotations[pb], nodeType=exu.NodeType.RotationRxyz,
    )
    platform_node = mbs.GetObject(platform)["nodeNumber"]
    m_weight = mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=platform_node, coordinate=2))
    mbs.AddLoad(ei.LoadCoordinate(markerNumber=m_weight, load=-p.mass * g.gravity))
    local_joints = geo.platform_joints(g.lm) - com
    for leg in range(3):
        tip = offsets_c[leg] @ np.array([g.lr, 0.0, 0.0])
        m_rod = mbs.AddMarker(ei.MarkerBodyPosition(bodyNumber=rods[leg], localPosition=tip.tolist()))
        m_plat = mbs.AddMarker(ei.MarkerBodyPosition(bodyNumber=platform, localPosition=local_joints[leg].tolist()))
        mbs.AddObject(ei.ObjectJointSpherical(markerNumbers=[m_rod, m_plat], constrainedAxes=[1, 1, 1]))

    friction = add_friction_connectors(mbs, prototype, m_ground, rod_nodes, angle_index,
                                       force_python=force_python_friction)
    mbs.Assemble()
    rod_offsets = [int(mbs.GetNodeODE2Index(n)) for n in rod_nodes]
    friction_coordinates = [rod_offsets[leg] + k for leg, k in friction.coordinates]
    return ExudynModel(
        sc, mbs, rod_nodes, rod_offsets, angle_index, angle_sign, angle_ref, np.array(offsets_c), rods,
        actuator_forces, load_offsets, platform, platform_node, com, int(mbs.GetNodeODE2Index(platform_node)),
        friction.objects, friction_coordinates, friction.mechanism, tuple(force_slots), motor_node,
        None if motor_node is None else int(mbs.GetNodeODE2Index(motor_node)), springs, ripple_object,
        ripple_function,
    )
