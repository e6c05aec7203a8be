"""The prepared controller: the data of a :class:`~workbench.control.spec.ControllerSpec`, one law step per call.

A :class:`Controller` is computed from the immutable description once: the
prototype and the model loaded, the gains fixed (designed at the start pose
``q0`` when the description gives a bandwidth), the linearised loops'
masses at ``q0``, and the model's evaluation with its warm-started forward
kinematics (:class:`~workbench.control.evaluation.ModelEvaluator`). It then
keeps the running state: the rod angles of the previous step (the warm
start, as the paper's controller solves FK every step) and counters.
:meth:`Controller.torque` evaluates the laws of :mod:`workbench.control.laws`
for one sample.
"""

from __future__ import annotations

import math

import numpy as np

from workbench.control.evaluation import ModelEvaluator
from workbench.control.gains import GainDesign, JointMargins, design_gains, loop_margins, loop_mass
from workbench.control.laws import control_forces, pd_forces
from workbench.control.spec import ControllerError, ControllerSpec, as_gain_vector
from workbench.errors import WorkbenchError
from workbench.robot.prototype import Geometry, Prototype

__all__ = ["Controller"]


class Controller:
    """A stateful PD / PD+ / computed-torque controller prepared from its description.

    Parameters
    ----------
    spec : ControllerSpec
    geometry : Geometry, optional
        The robot's geometry; the prototype's by default.
    prototype : Prototype, optional
        The prototype (its ``"true"`` model and friction law); loaded from
        ``spec.prototype`` by default.
    q0 : sequence of 3 floats, optional
        Start pose (m): the linearised loops' masses (and designed gains)
        are those of ``M(q0)``, and forward kinematics starts warm there.
        Needed when ``spec.bandwidth_hz > 0``.

    Attributes
    ----------
    spec : ControllerSpec
    geometry : Geometry
    prototype : Prototype or None
    model : DynamicModel or None
    kp, kd : tuple of 3 floats
        The gains used (designed or given).
    q0 : tuple of 3 floats or None
    masses : tuple of 3 floats or None
        ``m_j`` of the loops linearised at ``q0`` (None without ``q0``).
    design : GainDesign or None
        When the gains were designed.
    evaluator : ModelEvaluator or None
        The model's evaluation (PD+ and computed torque).
    steps : int

    Raises
    ------
    WorkbenchError
        :class:`ControllerError` for a description that cannot be prepared
        (``q0`` outside the workspace, no geometry), ``ModelFileError`` for
        a missing or invalid prototype or model file.

    Examples
    --------
    >>> spec = ControllerSpec("pdplus", 2.5e5, 2.5e4, "true", prototype="1")   # doctest: +SKIP
    >>> ctrl = Controller(spec, q0=(0.25, 0.25, 0.25))                          # doctest: +SKIP
    >>> tau = ctrl.torque(q, dq, qd, dqd, ddqd)                                 # doctest: +SKIP
    """

    def __init__(self, spec: ControllerSpec, geometry: Geometry | None = None, prototype: Prototype | None = None,
                 q0=None):
        self.spec = spec
        self.prototype = prototype if prototype is not None else spec.load_prototype()
        if geometry is None:
            if self.prototype is None:
                raise ControllerError("controller: prototype: the geometry of a prototype, or a geometry")
            geometry = self.prototype.geometry
        self.geometry = geometry
        self.model = spec.load_model(self.prototype)
        self.q0 = None if q0 is None else tuple(float(v) for v in q0)
        self.masses = None
        if self.q0 is not None and self.model is not None:
            try:
                m = self.model.mass_matrix(geometry, np.asarray(self.q0))[0]
            except WorkbenchError as exc:
                raise ControllerError(f"controller: linearisation at the start pose: {exc}") from None
            self.masses = loop_mass(spec.variant, m)
        self.design: GainDesign | None = None
        if spec.bandwidth_hz > 0:
            if self.masses is None:
                raise ControllerError("controller: bandwidth_hz: designed gains need the model and the start pose q0")
            self.design = design_gains(self.masses, float(spec.bandwidth_hz), float(spec.damping))
            self.kp, self.kd = self.design.kp, self.design.kd
        else:
            self.kp, self.kd = as_gain_vector(spec.kp, "Kp"), as_gain_vector(spec.kd, "Kd")
        self.evaluator = (ModelEvaluator(geometry, self.model, spec.friction, self.prototype)
                          if spec.uses_model else None)
        if self.evaluator is not None and self.q0 is not None:
            self.evaluator.solve_fk(self.q0)  # warm start at the start pose
        self._variant = spec.variant
        self.steps = 0

    def margins(self, step: float | None) -> tuple[JointMargins, ...]:
        """Stability margins of the loops linearised at ``q0`` (ZOH-sampled at ``step``; continuous for None)."""
        if self.masses is None:
            raise ControllerError("controller: margins: the loops are linearised at a start pose q0")
        return loop_margins(self.masses, self.kp, self.kd, step)

    def reset(self) -> None:
        """Forget the warm start and the step counter."""
        if self.evaluator is not None:
            self.evaluator.reset()
        self.steps = 0

    def torque(self, q, dq, qd, dqd, ddqd) -> list[float]:
        """Actuator forces of the control law for one sample.

        Parameters
        ----------
        q, dq : sequences of 3 floats
            Measured slider positions (m) and velocities (m/s).
        qd, dqd, ddqd : sequences of 3 floats
            Reference position, velocity, acceleration.

        Returns
        -------
        list of 3 floats
            Actuator forces (N).

        Raises
        ------
        ControllerError
            When an input is not finite, or forward kinematics fails at ``q``.
        """
        pd = pd_forces(self.kp, self.kd, q, dq, qd, dqd)
        if not all(math.isfinite(v) for v in pd):
            raise ControllerError(f"controller: inputs must be finite, got q = {list(q)}, dq = {list(dq)}, "
                                  f"qd = {list(qd)}, dqd = {list(dqd)}")
        self.steps += 1
        if self._variant != "pd" and not all(math.isfinite(v) for v in ddqd):
            raise ControllerError(f"controller: inputs must be finite, got ddqd = {list(ddqd)}")
        evaluator = self.evaluator
        return control_forces(self._variant, pd, ddqd, lambda ddq: evaluator.forces(q, dq, ddq))
