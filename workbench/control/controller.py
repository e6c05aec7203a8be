"""The running controller: one control law step per call, keeping the warm-started forward kinematics.

A :class:`Controller` binds an immutable :class:`~workbench.control.spec.ControllerSpec`
to a geometry (and, for exact friction compensation, a prototype) and keeps
the running state: the rod angles of the previous step (the warm start of
forward kinematics, as the paper's controller solves FK every step) and
counters. :meth:`Controller.torque` evaluates the laws of
:mod:`workbench.control.laws` for one sample.
"""

from __future__ import annotations

import math

from workbench.control.evaluation import ModelEvaluator
from workbench.control.laws import control_forces, pd_forces
from workbench.control.spec import ControllerError, ControllerSpec
from workbench.robot.prototype import Geometry, Prototype

__all__ = ["Controller"]


class Controller:
    """A stateful PD / PD+ / computed-torque controller.

    Parameters
    ----------
    spec : ControllerSpec
    geometry : Geometry
    prototype : Prototype, optional
        Needed when ``spec.friction == "prototype"``.

    Examples
    --------
    >>> proto = load_prototype(1)                                       # doctest: +SKIP
    >>> spec = ControllerSpec("pdplus", 2.5e5, 2.5e4, true_model(proto), "prototype")  # doctest: +SKIP
    >>> ctrl = Controller(spec, proto.geometry, proto)                  # doctest: +SKIP
    >>> tau = ctrl.torque(q, dq, qd, dqd, ddqd)                         # doctest: +SKIP
    """

    def __init__(self, spec: ControllerSpec, geometry: Geometry, prototype: Prototype | None = None):
        self.spec = spec
        self.geometry = geometry
        self.evaluator = (ModelEvaluator(geometry, spec.model, spec.friction, prototype)
                          if spec.uses_model else None)
        self._kp = spec.kp
        self._kd = spec.kd
        self._variant = spec.variant
        self.steps = 0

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
        pd = pd_forces(self._kp, self._kd, q, dq, qd, dqd)
        if not all(math.isfinite(v) for v in pd):
            raise ControllerError(f"controller: inputs must be finite, got q = {list(q)}, dq = {list(dq)}, "
                                  f"qd = {list(qd)}, dqd = {list(dqd)}")
        self.steps += 1
        if self._variant != "pd" and not all(math.isfinite(v) for v in ddqd):
            raise ControllerError(f"controller: inputs must be finite, got ddqd = {list(ddqd)}")
        evaluator = self.evaluator
        return control_forces(self._variant, pd, ddqd, lambda ddq: evaluator.forces(q, dq, ddq))
