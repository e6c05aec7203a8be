"""The robot model's generated programs: the regressor, a model's forces, M/C/G, the FK step and loop.

:mod:`workbench.robot.closed_form` writes the model generic in its number
type; tracing it with a :class:`~workbench.robot.tracer.Tape` gives the
straight-line :class:`~workbench.robot.tracer.Program` objects built here,
rendered as Python, as C (the native kernels of :mod:`workbench.robot.kernels`
and the native controller FMU) and counted (the paper's Table II):

* :func:`regressor_program`: the 3 x 79 regressor, or a model's forces
  ``W[:, cols] @ p`` with the parameter values as inputs or folded constants;
  :func:`trace_model_forces` records the same forces on a caller's tape;
* :func:`model_terms_programs`: ``M``, ``C`` and ``G`` of a model;
* :func:`regressor_form_program`: a model's forces in the regressor form
  ``tau = Y(q, dq, ddq) phi``, its parameters as inputs, only its columns computed;
* :func:`fk_step_program`: one Newton step of forward kinematics, and
  :func:`fk_newton_loop` the whole iteration with its retry from the level
  pose (:class:`~workbench.robot.newton.NewtonLoop`);
* :func:`rod_jacobian_program`: ``d phi / d q``.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

from workbench.robot import closed_form as cf
from workbench.robot.newton import NewtonLoop
from workbench.robot.prototype import Geometry
from workbench.robot.tracer import Program, Tape

__all__ = [
    "regressor_program",
    "trace_model_forces",
    "model_terms_programs",
    "regressor_form_program",
    "fk_step_program",
    "fk_newton_loop",
    "rod_jacobian_program",
    "home_rod_angle",
    "FK_TOLERANCE",
    "FK_MAX_ITERATIONS",
]

#: Forward kinematics converges when every edge residual ``(|S_i - S_j|^2 - lm^2)/2`` is below
#: ``FK_TOLERANCE * lm^2 / 2``, within ``FK_MAX_ITERATIONS`` Newton steps per start.
FK_TOLERANCE = 1e-13
FK_MAX_ITERATIONS = 25


def _constants(geometry: Geometry, gravity: float | None = None) -> cf.Constants:
    c = cf.constants(geometry)
    if gravity is not None:
        c = cf.Constants(c.rb, c.lr, c.lm, gravity, c.ux, c.uy)
    return c


def regressor_program(
    geometry: Geometry,
    columns: Sequence[int] | None = None,
    values: Sequence[float] | None = None,
    dq=None,
    ddq=None,
    gravity: float | None = None,
) -> Program:
    """Program of the regressor, or of a model's actuator forces.

    Parameters
    ----------
    geometry : Geometry
        Its lengths are folded in as constants.
    columns : sequence of int, optional
        Regressor columns of a model. Without them the program outputs the
        full 3 x 79 regressor, row by row.
    values : sequence of float, optional
        Parameter values to fold in as constants; without them they are the
        inputs ``p0 ..`` and the outputs are ``tau = W[:, columns] @ p``.
    dq, ddq : sequence of 3 floats, optional
        Fix velocities or accelerations as constants (zeros to obtain the
        gravity or mass-matrix terms); inputs otherwise.
    gravity : float, optional
        Override the geometry's gravity (0 for M and C).

    Inputs are ``q0..2, phi0..2, dq0..2, ddq0..2, sg0..2`` (``sg`` the
    regularised signs of ``dq``), then ``p0..`` when values are not folded.
    """
    tape = Tape()
    q, phi = tape.inputs("q", 3), tape.inputs("phi", 3)
    dqv = tape.inputs("dq", 3) if dq is None else tuple(float(v) for v in dq)
    ddqv = tape.inputs("ddq", 3) if ddq is None else tuple(float(v) for v in ddq)
    sg = tape.inputs("sg", 3)
    order = [*q, *phi, *(dqv if dq is None else ()), *(ddqv if ddq is None else ()), *sg]
    if columns is None:
        w = cf.regressor_scalar(_constants(geometry, gravity), q, phi, dqv, ddqv, fn=tape, sign=_sign_by(dqv, sg))
        return tape.program([e for row in w for e in row], order)
    if values is None:
        p = tape.inputs("p", len(columns))
        order += list(p)
    else:
        p = tuple(float(v) for v in values)
    out = trace_model_forces(tape, geometry, q, phi, dqv, ddqv, sg, columns, p, gravity)
    return tape.program(out, order)


def _sign_by(dq, sg):
    """The Coulomb columns' sign: ``sg[i]`` for the traced ``dq[i]``, the exact sign of a number."""
    sign_of = {id(v): s for v, s in zip(dq, sg)}

    def sign(v):
        if id(v) in sign_of:
            return sign_of[id(v)]
        return 0.0 if v == 0 else math.copysign(1.0, v)

    return sign


def trace_model_forces(tape: Tape, geometry: Geometry, q, phi, dq, ddq, sg, columns: Sequence[int], values,
                       gravity: float | None = None) -> list:
    """Record a model's actuator forces ``W(q, dq, ddq)[:, columns] @ values`` on ``tape``.

    ``sg`` are the regularised signs of ``dq`` (the Coulomb columns); the
    products are summed column by column in the order given.
    """
    w = cf.regressor_scalar(_constants(geometry, gravity), q, phi, dq, ddq, fn=tape, sign=_sign_by(dq, sg))
    out = []
    for i in range(3):
        acc = 0.0
        for col, pv in zip(columns, values):
            acc = acc + w[i][col] * pv
        out.append(acc)
    return out


def model_terms_programs(geometry: Geometry, columns: Sequence[int], values: Sequence[float]) -> dict[str, Program]:
    """Programs of ``M`` (9 outputs, row-major), ``C`` and ``G`` of a model.

    The rigid-body and actuator columns only (friction is not part of M, C,
    G). ``G = W(q, 0, 0) p``; ``M`` column ``k`` is ``W(q, 0, e_k) p`` with
    gravity off; ``C = W(q, dq, 0) p`` with gravity off.
    """
    keep = [(c, v) for c, v in zip(columns, values) if c < 73]
    cols = [c for c, _ in keep]
    vals = [v for _, v in keep]
    g = regressor_program(geometry, cols, vals, dq=(0, 0, 0), ddq=(0, 0, 0))
    c = regressor_program(geometry, cols, vals, ddq=(0, 0, 0), gravity=0.0)
    # M: one trace with symbolic ddq, zero velocity and gravity: tau = M ddq;
    # its columns are the coefficients of ddq_k, obtained by tracing with unit ddq.
    tape = Tape()
    q, phi = tape.inputs("q", 3), tape.inputs("phi", 3)
    sg = tape.inputs("sg", 3)
    outs = [[None] * 3 for _ in range(3)]
    for k in range(3):
        e = [0.0, 0.0, 0.0]
        e[k] = 1.0
        w = cf.regressor_scalar(_constants(geometry, 0.0), q, phi, (0.0, 0.0, 0.0), e, fn=tape, sign=lambda v: 0.0)
        for i in range(3):
            acc = 0.0
            for col, pv in zip(cols, vals):
                acc = acc + w[i][col] * pv
            outs[i][k] = acc
    m = tape.program([outs[i][k] for i in range(3) for k in range(3)], [*q, *phi, *sg])
    return {"M": m, "C": c, "G": g}


def regressor_form_program(geometry: Geometry, basis: Sequence[Mapping[int, float]]) -> Program:
    """Program of a model's forces in the regressor form ``tau = Y(q, dq, ddq) phi``.

    Parameters
    ----------
    geometry : Geometry
        Its lengths are folded in as constants.
    basis : sequence of mappings
        One per model parameter: ``{regressor column index: weight}``; column
        ``j`` of ``Y`` is ``sum_k weight_k W[:, k]`` (one entry of weight 1
        for a parameter that multiplies one column).

    Inputs are ``q0..2, phi0..2, dq0..2, ddq0..2, sg0..2`` then the parameter
    values ``p0..``, which are not folded in: the program is the regressor
    times the identified vector, as a controller evaluates it. One trace
    computes every column, so the kinematics the columns share is computed
    once, and dead-code elimination keeps only what the model's columns need.
    """
    tape = Tape()
    q, phi, dq, ddq, sg = (tape.inputs(name, 3) for name in ("q", "phi", "dq", "ddq", "sg"))
    p = tape.inputs("p", len(basis))
    w = cf.regressor_scalar(_constants(geometry), q, phi, dq, ddq, fn=tape, sign=_sign_by(dq, sg))
    out = []
    for i in range(3):
        acc = 0.0
        for pj, weights in zip(p, basis):
            y = 0.0
            for col, wt in weights.items():
                y = y + w[i][int(col)] * float(wt)
            acc = acc + y * pj
        out.append(acc)
    return tape.program(out, [*q, *phi, *dq, *ddq, *sg, *p])


def fk_step_program(geometry: Geometry) -> Program:
    """Program of one Newton step of forward kinematics.

    Inputs ``q0..2, phi0..2``; outputs the new rod angles and the three edge
    residuals ``(|S_i - S_j|^2 - lm^2)/2`` before the step.
    """
    tape = Tape()
    q, phi = tape.inputs("q", 3), tape.inputs("phi", 3)
    new, res = cf.fk_newton_step(_constants(geometry), q, phi, fn=tape)
    return tape.program([*new, *res], [*q, *phi])


def home_rod_angle(geometry: Geometry) -> float:
    """Rod angle of the level home pose (all three rods alike, rad)."""
    return math.asin((geometry.rm - geometry.rb) / geometry.lr)


def fk_newton_loop(geometry: Geometry) -> NewtonLoop:
    """Forward kinematics by Newton-Raphson: :func:`fk_step_program` iterated, retried from the level pose.

    Converged when every edge residual is below ``FK_TOLERANCE * lm^2 / 2``;
    accepted when every rod angle is below 1.5 rad in magnitude (the other
    solution branches fold the rods past horizontal).
    """
    home = home_rod_angle(geometry)
    return NewtonLoop(fk_step_program(geometry), FK_TOLERANCE * geometry.lm * geometry.lm / 2,
                      FK_MAX_ITERATIONS, 1.5, (home, home, home))


def rod_jacobian_program(geometry: Geometry) -> Program:
    """Program of ``d phi / d q`` (inputs ``q0..2, phi0..2``; 9 outputs, row-major by rod)."""
    tape = Tape()
    q, phi = tape.inputs("q", 3), tape.inputs("phi", 3)
    jac = cf.rod_angle_jacobian(_constants(geometry), q, phi, fn=tape)
    return tape.program([e for row in jac for e in row], [*q, *phi])


