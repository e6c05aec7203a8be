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

Parametric form (``parameters``, with the model of :func:`parametric_model`):
the same operations in the same order, with the model's values read from the
FMU's ``theta_`` parameters where the folded form writes constants. The
values enter the trace only as factors of the regressor's entries and the
friction terms (``acc + W[i, c] * value``, ``Fc * sign + Fv * dq``), which the
tracer folds only by IEEE operations it would do at run time too (products
and sums of numbers, ``x * 1``, ``x * -1``); so one compiled FMU serves every
model with the same non-zero columns, smoothing velocity and friction law,
and gives each the folded form's floats, the Python controller's (the tests
check it). The non-zero pattern is part of the program: a value that is zero
in one model and not in another gives another program.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from workbench.control.evaluation import _N_MODEL, _trace_friction
from workbench.control.laws import control_forces, pd_forces
from workbench.robot import dynamics as dyn
from workbench.robot.codegen import trace_model_forces
from workbench.robot.friction import linear_friction, smooth_sign
from workbench.robot.prototype import Geometry
from workbench.robot.tracer import Program, Tape

__all__ = ["folded_law_program", "parametric_model"]


def parametric_model(model, friction: str):
    """The columns the folded law uses, as a model of one parameter per column valued zero, and their values.

    Parameters
    ----------
    model : DynamicModel
    friction : str
        ``"model"`` keeps the model's non-zero ``Fc, Fv`` as parameters; ``"none"`` and ``"prototype"``
        (the prototype's own law, folded) do not use them.

    Returns
    -------
    template : DynamicModel
        Named ``"parametric"``, kind ``model.kind``, the model's smoothing velocity; its ``columns`` are the
        non-zero entries of :meth:`~workbench.robot.dynamic_model.DynamicModel.equivalent_vector` the law
        uses, in column order, and its values zero (the FMU's start values: a run sets them).
    values : ndarray
        The model's values of those columns (what the ``theta_`` parameters are set to).
    """
    from dataclasses import replace

    phi = model.equivalent_vector()
    used = _N_MODEL if friction != "model" else dyn.N_PARAMETERS
    idx = [i for i in range(used) if phi[i] != 0.0]
    names = tuple(dyn.PARAMETER_NAMES[i] for i in idx)
    template = replace(model, name="parametric", keys=names, columns=names, values=np.zeros(len(idx)), std=None,
                       combinations=tuple({n: 1.0} for n in names), weights=(), covariance=None, provenance={},
                       prototype="", allow_nonphysical=False)
    return template, phi[idx].astype(float)


def folded_law_program(geometry: Geometry, variant: str, model, friction: str, n_model: int,
                       prototype=None, parameters: Sequence[int] | None = None) -> Program:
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
        Number of model-value inputs ``p`` of the FMU's core.
    prototype : Prototype, optional
        Whose friction law ``"prototype"`` compensates (Stribeck, revolute Coulomb).
    parameters : sequence of int, optional
        Parametric form: the regressor columns whose values are the inputs ``p`` (in order, ``n_model`` of
        them; :func:`parametric_model`); ``model`` then gives only its smoothing velocity, every other
        column is zero.
    """
    tape = Tape()
    u, kp, kd = tape.inputs("u", 15), tape.inputs("kp", 3), tape.inputs("kd", 3)
    eps, phi, p = tape.input("eps"), tape.inputs("phi", 3), tape.inputs("p", n_model)
    q, dq, qd, dqd, ddqd = u[0:3], u[3:6], u[6:9], u[9:12], u[12:15]
    value: dict[int, Any]  # a column's value: a number (folded) or the input holding it (parametric)
    if parameters is None:
        phi_m = model.equivalent_vector()
        value = {i: float(phi_m[i]) for i in range(dyn.N_PARAMETERS) if phi_m[i] != 0.0}
    else:
        if len(parameters) != n_model:
            raise ValueError(f"{len(parameters)} parametric columns for {n_model} model inputs")
        value = {int(i): p[k] for k, i in enumerate(parameters)}
    terms = [(i, value[i]) for i in range(_N_MODEL) if i in value]
    v_eps = float(model.smoothing_velocity)
    sg = [smooth_sign(v, v_eps, tape) for v in dq]

    def friction_forces():
        if friction == "model":  # as _trace_friction, the values (a zero one folded) from the same place
            return [linear_friction(dq[i], value.get(73 + 2 * i, 0.0), value.get(74 + 2 * i, 0.0), v_eps, tape)
                    for i in range(3)]
        return _trace_friction(tape, geometry, friction, model, prototype, q, phi, dq)

    def model_forces(ddq):
        tau = trace_model_forces(tape, geometry, q, phi, dq, ddq, sg, [c for c, _ in terms], [v for _, v in terms])
        f = friction_forces()
        return [tau[i] + f[i] for i in range(3)]

    tau = control_forces(variant, pd_forces(kp, kd, q, dq, qd, dqd), ddqd, model_forces)
    return tape.program(tau, [*u, *kp, *kd, eps, *phi, *p])
