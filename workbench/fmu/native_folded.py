"""The control laws of a native controller with the model folded in, as the Python controller evaluates them.

:func:`workbench.fmu.native_build.law_program` keeps the model's values as inputs
(the FMU's ``theta_`` parameters, switchable friction compensation), which
sums the friction columns with the other columns: the same forces within
round-off, not bit for bit those of the Python controller FMU. The Python
controller (:class:`workbench.control.controller.Controller`) evaluates
:func:`workbench.control.evaluation.evaluator_program`: the rigid-body and
actuator columns with the values folded in as constants, then the
compensated friction added joint by joint, inside
:func:`workbench.control.laws.control_forces`. :func:`folded_law_program`
traces exactly that, with the inputs of :func:`~workbench.fmu.native_build.law_program`
(so the native FMU's C core runs it unchanged), so a native controller
generated with it gives the Python controller's floats. Its model values and
friction compensation are fixed when it is generated: the ``theta_``
parameters and ``friction_compensation`` of such an FMU do not change the law.
"""

from __future__ import annotations

from workbench.control.evaluation import _N_MODEL, _trace_friction
from workbench.control.laws import control_forces, pd_forces
from workbench.robot.codegen import trace_model_forces
from workbench.robot.friction import smooth_sign
from workbench.robot.prototype import Geometry
from workbench.robot.tracer import Program, Tape

__all__ = ["folded_law_program"]


def folded_law_program(geometry: Geometry, variant: str, model, friction: str, n_model: int,
                       prototype=None) -> Program:
    """The law ``variant`` with ``model``'s forces folded in (inputs as :func:`~workbench.fmu.native_build.law_program`).

    Parameters
    ----------
    geometry : Geometry
    variant : str
        ``"pd"``, ``"pdplus"`` or ``"computed_torque"``.
    model : DynamicModel
        The controller's model (any form: its equivalent vector is folded in).
    friction : str
        ``"model"``, ``"none"`` or ``"prototype"``: the compensation folded in.
    n_model : int
        Number of model-value inputs ``p`` of the FMU's core (unused here).
    prototype : Prototype, optional
        Whose friction law ``"prototype"`` compensates (Stribeck, revolute Coulomb).
    """
    tape = Tape()
    u, kp, kd = tape.inputs("u", 15), tape.inputs("kp", 3), tape.inputs("kd", 3)
    eps, phi, p = tape.input("eps"), tape.inputs("phi", 3), tape.inputs("p", n_model)
    q, dq, qd, dqd, ddqd = u[0:3], u[3:6], u[6:9], u[9:12], u[12:15]
    phi_m = model.equivalent_vector()
    terms = [(int(i), float(phi_m[i])) for i in range(_N_MODEL) if phi_m[i] != 0.0]
    sg = [smooth_sign(v, float(model.smoothing_velocity), tape) for v in dq]

    def model_forces(ddq):
        tau = trace_model_forces(tape, geometry, q, phi, dq, ddq, sg, [c for c, _ in terms], [v for _, v in terms])
        f = _trace_friction(tape, geometry, friction, model, prototype, q, phi, dq)
        return [tau[i] + f[i] for i in range(3)]

    tau = control_forces(variant, pd_forces(kp, kd, q, dq, qd, dqd), ddqd, model_forces)
    return tape.program(tau, [*u, *kp, *kd, eps, *phi, *p])
