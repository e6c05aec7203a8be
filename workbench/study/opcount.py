"""Table II analogue: operations (and time) to evaluate a model from generated code, as M, C, G and as Y phi.

The straight-line code comes from :func:`workbench.robot.codegen.model_terms_programs`
(a tracer over :mod:`workbench.robot.closed_form` with constant folding,
common-subexpression elimination by hash-consing and dead-code elimination);
this module counts its operations per term and times the generated Python
per evaluation. What follows is how the terms are defined.

:func:`workbench.robot.closed_form.regressor_scalar` is generic over its number
type; traced with tracer variables for the slider positions ``q``, the rod
angles ``phi`` and the velocities ``dq``, it gives the regressor as code. A model's
terms follow the paper's eqs. (7)-(12) on the regressor:

* ``G(q) = W(q, 0, 0) Phi``,
* column ``k`` of ``M(q)``: ``W(q, 0, u_k) Phi - G``,
* ``C(q, dq) = W(q, dq, 0) Phi - G``,

with ``Phi`` the model's parameter values at their columns (the friction
columns are left out: they are neither M, C nor G), folded into the code as
constants, so a parameter a model does not have costs nothing. Additions
count ``+``, ``-`` and negations; multiplications ``*`` and ``/``; ``sin``,
``cos`` and ``sqrt`` apart. ``M+C+G`` is the sum of the three programs (they
share the kinematic subexpressions, which a joint program would compute
once).

The second form, :func:`count_regressor_form`, is the regressor form
``tau = Y(q, dq, ddq) phi`` (:func:`workbench.robot.codegen.regressor_form_program`):
one program for the whole force, the identified values as inputs (not
folded), only the model's columns computed and the kinematics they share
computed once. Friction columns are left out here too, so both forms count
the same physics (rigid bodies and ``J``); ``ddq`` is an input of this form,
while ``M`` is counted as its nine entries, without the product ``M ddq``.

The rod angles ``phi`` (from forward kinematics, needed by both models) are
inputs, not counted. The counts depend on how the expressions are written (this parametrisation:
rod angles as dependent coordinates, 3x3 cofactor solves), so they are
comparable between Model 1 and Model 2, not with the paper's counts digit
for digit.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

__all__ = ["TermCount", "ModelCount", "count_model", "RegressorCount", "count_regressor_form", "rigid_basis", "TERMS"]

TERMS = ("M", "C", "G", "M+C+G")
_N_RIGID = 73  # 70 body parameters + J1..J3; 73..78 are friction


@dataclass(frozen=True)
class TermCount:
    """Operations of one term's generated code.

    Attributes
    ----------
    additions, multiplications, functions : int
        ``+/-``, ``x/÷`` and ``sin/cos/sqrt`` after common-subexpression elimination.
    microseconds : float
        Time of one evaluation of the generated Python code (best of several).
    """

    additions: int
    multiplications: int
    functions: int
    microseconds: float


@dataclass(frozen=True)
class ModelCount:
    """Table II row group of one model.

    Attributes
    ----------
    model : str
    n_parameters : int
        Non-friction parameters of the model.
    terms : dict
        Term name (``M``, ``C``, ``G``, ``M+C+G``) -> TermCount.
    """

    model: str
    n_parameters: int
    terms: dict


def _time_us(fn, args, n: int = 300) -> float:
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            fn(*args)
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def _arguments(program, sample: dict) -> tuple:
    """Input values for a program, by input name (``q1``/``q0`` style indices, any prefix)."""
    import re

    base0 = any(re.fullmatch(r"[A-Za-z_]+0", n) for n in program.input_names)
    out = []
    for name in program.input_names:
        m = re.fullmatch(r"([A-Za-z_]+?)(\d+)", name)
        prefix, k = (m.group(1), int(m.group(2)) - (0 if base0 else 1)) if m else (name, 0)
        out.append(float(sample.get(prefix, (0.01, 0.01, 0.01))[k]))
    return tuple(out)


def count_model(name: str, geometry, columns, values, timed: bool = True) -> ModelCount:
    """Count and time the generated M, C, G code of one model.

    Parameters
    ----------
    name : str
        Label (``complete``, ``reduced``, ``true``).
    geometry : Geometry
    columns : sequence of int
        The model's regressor columns (:attr:`~workbench.robot.dynamic_model.DynamicModel.column_indices`).
    values : sequence of float
        The parameter values.
    timed : bool
        Time the generated Python (otherwise ``microseconds`` is NaN).

    Returns
    -------
    ModelCount
    """
    from workbench.robot.codegen import model_terms_programs
    from workbench.robot.kinematics import forward_kinematics

    cols = [int(c) for c in columns]
    progs = model_terms_programs(geometry, cols, [float(v) for v in values])
    cfg = forward_kinematics(geometry, [0.27, 0.22, 0.25])
    sample = {"q": cfg.q[0], "phi": cfg.phi[0], "dq": (0.1, -0.05, 0.08), "ddq": (0.0, 0.0, 0.0),
              "sg": (1.0, -1.0, 1.0)}
    out = {}
    total_a = total_m = total_f = 0
    total_us = 0.0
    for key in ("M", "C", "G"):
        p = progs[key]
        cnt = p.count()
        us = _time_us(p.compile(f"term_{key}"), _arguments(p, sample)) if timed else math.nan
        out[key] = TermCount(cnt.additions, cnt.multiplications, cnt.functions, us)
        total_a, total_m, total_f, total_us = (total_a + cnt.additions, total_m + cnt.multiplications,
                                               total_f + cnt.functions, total_us + us)
    out["M+C+G"] = TermCount(total_a, total_m, total_f, total_us)
    return ModelCount(name, sum(1 for c in cols if c < _N_RIGID), out)


@dataclass(frozen=True)
class RegressorCount:
    """Operations of a model's forces in the regressor form ``tau = Y(q, dq, ddq) phi``.

    Attributes
    ----------
    model : str
    n_parameters : int
        The model's parameters that have a rigid-body or ``J`` column (the ones counted).
    additions, multiplications, functions : int
        ``+/-``, ``x/÷`` and ``sin/cos/sqrt`` of the one program.
    microseconds : float
        Time of one evaluation of the generated Python (NaN when not timed).
    """

    model: str
    n_parameters: int
    additions: int
    multiplications: int
    functions: int
    microseconds: float

    @property
    def operations(self) -> int:
        """``+/-`` and ``x/÷`` together (what the paper's 5998 and 574 add up)."""
        return self.additions + self.multiplications


def rigid_basis(model) -> list[dict[int, float]]:
    """Per parameter of a model, its rigid-body and ``J`` columns with their weights; parameters without any dropped.

    Parameters
    ----------
    model : DynamicModel

    Returns
    -------
    list of dict
        ``{regressor column index: weight}``, in the model's parameter order.
    """
    import numpy as np

    out = []
    for row in np.asarray(model.basis):
        cols = {int(k): float(row[k]) for k in np.flatnonzero(row) if k < _N_RIGID}
        if cols:
            out.append(cols)
    return out


def count_regressor_form(name: str, geometry, model, timed: bool = False) -> RegressorCount:
    """Count (and time) a model's forces in the regressor form, its friction columns left out.

    Parameters
    ----------
    name : str
        Label.
    geometry : Geometry
    model : DynamicModel
        Its own parameters (tied ones multiply their weighted sum of columns).
    timed : bool
        Time the generated Python.

    Returns
    -------
    RegressorCount
    """
    import numpy as np

    from workbench.robot.codegen import regressor_form_program
    from workbench.robot.kinematics import forward_kinematics

    basis = rigid_basis(model)
    prog = regressor_form_program(geometry, basis)
    cnt = prog.count()
    us = math.nan
    if timed:
        cfg = forward_kinematics(geometry, [0.27, 0.22, 0.25])
        keep = [j for j, row in enumerate(np.asarray(model.basis)) if np.any(row[:_N_RIGID])]
        sample = {"q": cfg.q[0], "phi": cfg.phi[0], "dq": (0.1, -0.05, 0.08), "ddq": (0.3, -0.2, 0.1),
                  "sg": (1.0, -1.0, 1.0), "p": [float(model.values[j]) for j in keep]}
        us = _time_us(prog.compile("regressor_form"), _arguments(prog, sample))
    return RegressorCount(name, len(basis), cnt.additions, cnt.multiplications, cnt.functions, us)
