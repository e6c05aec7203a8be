"""Straight-line code generation from the scalar robot model: Python, C and operation counts.

:mod:`workbench.robot.closed_form` is written generic in its number type.
Running it on :class:`Var` tracer values records every arithmetic operation
on a :class:`Tape` as single-assignment code, with

* constant folding (``x*0``, ``x*1``, ``x+0``, numbers combined at trace time),
* common-subexpression elimination by hash-consing (an operation on the same
  operands is recorded once; commutative operands are ordered),
* dead-code elimination from the requested outputs.

From the resulting :class:`Program` come a Python function compiled with
:func:`exec`, C source (the native controller FMU and the native kernels of
:mod:`workbench.robot.native`) and the count of additions and
multiplications (the paper's Table II). :func:`fast_function` gives the
fastest single-sample form available: a native kernel, else the Python
function.

The programs the workbench uses are built by :func:`regressor_program`
(the 3 x 79 regressor, or a model's forces ``W[:, cols] @ p`` with the
parameter values as inputs or folded constants) and :func:`fk_step_program`
(one Newton step of forward kinematics).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, Sequence

from workbench.robot import closed_form as cf
from workbench.robot.prototype import Geometry

__all__ = [
    "Tape",
    "Var",
    "Program",
    "OperationCount",
    "regressor_program",
    "model_terms_programs",
    "fk_step_program",
    "rod_jacobian_program",
    "fk_solver_c_source",
    "fast_function",
    "SampleModel",
]

_COMMUTATIVE = {"add", "mul"}
_PY = {"add": "{} + {}", "sub": "{} - {}", "mul": "{} * {}", "div": "{} / {}", "neg": "-{}",
       "sin": "sin({})", "cos": "cos({})", "sqrt": "sqrt({})"}


class Var:
    """A traced scalar: the result of one recorded operation (or an input)."""

    __slots__ = ("tape", "index")

    def __init__(self, tape: "Tape", index: int):
        self.tape, self.index = tape, index

    def __add__(self, o):
        return self.tape.emit("add", self, o)

    def __radd__(self, o):
        return self.tape.emit("add", o, self)

    def __sub__(self, o):
        return self.tape.emit("sub", self, o)

    def __rsub__(self, o):
        return self.tape.emit("sub", o, self)

    def __mul__(self, o):
        return self.tape.emit("mul", self, o)

    def __rmul__(self, o):
        return self.tape.emit("mul", o, self)

    def __truediv__(self, o):
        return self.tape.emit("div", self, o)

    def __rtruediv__(self, o):
        return self.tape.emit("div", o, self)

    def __neg__(self):
        return self.tape.emit("neg", self)

    def __pos__(self):
        return self

    def __pow__(self, n):
        if n != 2:
            raise ValueError("the tracer supports only squares")
        return self * self


def _key(x):
    return ("v", x.index) if isinstance(x, Var) else ("c", float(x))


class Tape:
    """A recording of single-assignment operations on :class:`Var` values."""

    def __init__(self):
        self.ops: list[tuple] = []  # (op, a, b) with operands Var or float; inputs as ("input", name, None)
        self._memo: dict = {}

    def input(self, name: str) -> Var:
        """A new input variable."""
        self.ops.append(("input", name, None))
        return Var(self, len(self.ops) - 1)

    def inputs(self, prefix: str, n: int) -> tuple[Var, ...]:
        """``n`` inputs named ``prefix0 .. prefix{n-1}``."""
        return tuple(self.input(f"{prefix}{i}") for i in range(n))

    # math functions for closed_form's ``fn`` argument
    def sin(self, x):
        return math.sin(x) if not isinstance(x, Var) else self.emit("sin", x)

    def cos(self, x):
        return math.cos(x) if not isinstance(x, Var) else self.emit("cos", x)

    def sqrt(self, x):
        return math.sqrt(x) if not isinstance(x, Var) else self.emit("sqrt", x)

    def emit(self, op: str, a, b=None):
        """Record ``op(a, b)``, folding constants and reusing identical operations."""
        av, bv = isinstance(a, Var), isinstance(b, Var)
        if b is None and op in ("neg", "sin", "cos", "sqrt"):
            if not av:
                return {"neg": lambda x: -x, "sin": math.sin, "cos": math.cos, "sqrt": math.sqrt}[op](a)
            if op == "neg":
                src = self.ops[a.index]
                if src[0] == "neg":
                    return src[1]
        elif not av and not bv:
            return {"add": a + b, "sub": a - b, "mul": a * b, "div": a / b}[op]
        else:
            if op == "add":
                if not av and a == 0:
                    return b
                if not bv and b == 0:
                    return a
            elif op == "sub":
                if not bv and b == 0:
                    return a
                if not av and a == 0:
                    return self.emit("neg", b)
                if av and bv and a.index == b.index:
                    return 0.0
            elif op == "mul":
                for x, y, xv in ((a, b, av), (b, a, bv)):
                    if not xv:
                        if x == 0:
                            return 0.0
                        if x == 1:
                            return y
                        if x == -1:
                            return self.emit("neg", y)
            elif op == "div":
                if not bv:
                    if b == 1:
                        return a
                    if b == -1:
                        return self.emit("neg", a)
                if not av and a == 0:
                    return 0.0
        if op in _COMMUTATIVE and _key(a) > _key(b):
            a, b = b, a
        key = (op, _key(a), _key(b) if b is not None else None)
        hit = self._memo.get(key)
        if hit is not None:
            return hit
        self.ops.append((op, a, b))
        v = Var(self, len(self.ops) - 1)
        self._memo[key] = v
        return v

    def program(self, outputs: Sequence, input_order: Sequence[Var]) -> "Program":
        """Keep only what ``outputs`` need, as a :class:`Program`."""
        live = set()
        stack = [o.index for o in outputs if isinstance(o, Var)]
        while stack:
            i = stack.pop()
            if i in live:
                continue
            live.add(i)
            _, a, b = self.ops[i]
            for x in (a, b):
                if isinstance(x, Var):
                    stack.append(x.index)
        names = {v.index: self.ops[v.index][1] for v in input_order}
        body = []
        for i, (op, a, b) in enumerate(self.ops):
            if i in live and op != "input":
                body.append((i, op, a, b))
        return Program(tuple(self.ops[v.index][1] for v in input_order), tuple(body), tuple(outputs), names)


@dataclass(frozen=True)
class OperationCount:
    """Arithmetic operations of a program, as the paper's Table II counts them."""

    additions: int
    multiplications: int
    functions: int

    def __add__(self, other: "OperationCount") -> "OperationCount":
        return OperationCount(self.additions + other.additions, self.multiplications + other.multiplications,
                              self.functions + other.functions)


@dataclass(frozen=True)
class Program:
    """Straight-line single-assignment code with named inputs and ordered outputs."""

    input_names: tuple[str, ...]
    body: tuple[tuple, ...]
    outputs: tuple
    _names: dict

    def _ref(self, x, const) -> str:
        if isinstance(x, Var):
            return self._names.get(x.index, f"t{x.index}")
        return const(float(x))

    def count(self) -> OperationCount:
        """Additions/subtractions, multiplications/divisions and function calls.

        A negation counts as an addition (a subtraction from zero), as it
        would in the paper's count of ``+/-``.
        """
        adds = sum(1 for _, op, _, _ in self.body if op in ("add", "sub", "neg"))
        muls = sum(1 for _, op, _, _ in self.body if op in ("mul", "div"))
        funcs = sum(1 for _, op, _, _ in self.body if op in ("sin", "cos", "sqrt"))
        return OperationCount(adds, muls, funcs)

    def python_source(self, name: str) -> str:
        """Python source of a function ``name(*inputs) -> tuple of outputs``."""
        lines = [f"def {name}({', '.join(self.input_names)}):"]
        for i, op, a, b in self.body:
            lines.append(f"    t{i} = " + _PY[op].format(self._ref(a, repr), *(() if b is None else (self._ref(b, repr),))))
        lines.append("    return (" + ", ".join(self._ref(o, repr) for o in self.outputs) + ",)")
        return "\n".join(lines) + "\n"

    def compile(self, name: str = "generated") -> Callable:
        """The program as a Python function."""
        namespace = {"sin": math.sin, "cos": math.cos, "sqrt": math.sqrt}
        exec(compile(self.python_source(name), f"<generated {name}>", "exec"), namespace)
        return namespace[name]

    def c_source(self, name: str, inputs: str = "in", outputs: str = "out") -> str:
        """C99 source of ``void name(const double *in, double *out)``."""
        index = {n: k for k, n in enumerate(self.input_names)}

        def const(v: float) -> str:
            return repr(v) if math.isfinite(v) else "NAN"

        def ref(x) -> str:
            if isinstance(x, Var) and x.index in self._names:
                return f"{inputs}[{index[self._names[x.index]]}]"
            return self._ref(x, const)

        lines = [f"static void {name}(const double *{inputs}, double *{outputs})", "{"]
        for i, op, a, b in self.body:
            lines.append(f"    const double t{i} = " + _PY[op].format(ref(a), *(() if b is None else (ref(b),))) + ";")
        for k, o in enumerate(self.outputs):
            lines.append(f"    {outputs}[{k}] = {ref(o)};")
        lines.append("}")
        return "\n".join(lines) + "\n"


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
    sign_of = {id(v): s for v, s in zip(dqv, sg)}

    def sign(v):
        if id(v) in sign_of:
            return sign_of[id(v)]
        return 0.0 if v == 0 else math.copysign(1.0, v)

    w = cf.regressor_scalar(_constants(geometry, gravity), q, phi, dqv, ddqv, fn=tape, sign=sign)
    if columns is None:
        return tape.program([e for row in w for e in row], order)
    if values is None:
        p = tape.inputs("p", len(columns))
        order += list(p)
    else:
        p = tuple(float(v) for v in values)
    out = []
    for i in range(3):
        acc = 0.0
        for col, pv in zip(columns, p):
            acc = acc + w[i][col] * pv
        out.append(acc)
    return tape.program(out, order)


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


def fk_step_program(geometry: Geometry) -> Program:
    """Program of one Newton step of forward kinematics.

    Inputs ``q0..2, phi0..2``; outputs the new rod angles and the three edge
    residuals ``(|S_i - S_j|^2 - lm^2)/2`` before the step.
    """
    tape = Tape()
    q, phi = tape.inputs("q", 3), tape.inputs("phi", 3)
    new, res = cf.fk_newton_step(_constants(geometry), q, phi, fn=tape)
    return tape.program([*new, *res], [*q, *phi])


def fk_solver_c_source(geometry: Geometry, name: str = "fk_solve", tol: float = 1e-13, max_iter: int = 25) -> str:
    """C source of forward kinematics by Newton-Raphson around :func:`fk_step_program`.

    Exports ``void name(const double *in, double *out)`` with ``in = q0..2,
    phi0..2`` (the warm start) and ``out = phi0..2, iterations`` (0 when it
    did not converge). The loop is that of
    :func:`workbench.robot.closed_form.forward_kinematics_scalar` with the
    same threshold, operation for operation, so the angles are the same
    floats.
    """
    c = cf.constants(geometry)
    lim = tol * c.lm * c.lm / 2
    step = fk_step_program(geometry).c_source(f"{name}_step")
    return f"""#include <math.h>

{step}
void {name}(const double *in, double *out)
{{
    double x[6], y[6];
    int it;
    x[0] = in[0]; x[1] = in[1]; x[2] = in[2];
    x[3] = in[3]; x[4] = in[4]; x[5] = in[5];
    out[0] = x[3]; out[1] = x[4]; out[2] = x[5]; out[3] = 0.0;
    for (it = 1; it <= {int(max_iter)}; it++) {{
        {name}_step(x, y);
        if (fabs(y[3]) < {lim!r} && fabs(y[4]) < {lim!r} && fabs(y[5]) < {lim!r}) {{
            if (fabs(x[3]) < 1.5 && fabs(x[4]) < 1.5 && fabs(x[5]) < 1.5) {{
                out[0] = x[3]; out[1] = x[4]; out[2] = x[5]; out[3] = (double)it;
            }}
            return;
        }}
        x[3] = y[0]; x[4] = y[1]; x[5] = y[2];
        if (!isfinite(x[3]) || !isfinite(x[4]) || !isfinite(x[5])) return;
    }}
}}
"""


def rod_jacobian_program(geometry: Geometry) -> Program:
    """Program of ``d phi / d q`` (inputs ``q0..2, phi0..2``; 9 outputs, row-major by rod)."""
    tape = Tape()
    q, phi = tape.inputs("q", 3), tape.inputs("phi", 3)
    jac = cf.rod_angle_jacobian(_constants(geometry), q, phi, fn=tape)
    return tape.program([e for row in jac for e in row], [*q, *phi])


@lru_cache(maxsize=16)
def _compiled(geometry: Geometry, columns, values, kind: str):
    if kind == "fk":
        return fk_step_program(geometry).compile("fk_step")
    if kind == "jphi":
        return rod_jacobian_program(geometry).compile("rod_jacobian")
    return regressor_program(geometry, columns, values).compile("regressor")


@lru_cache(maxsize=64)
def _kernel(geometry: Geometry, columns, values, kind: str):
    from workbench.robot.native import compile_kernel, native_kernel

    if kind == "fk_solve":
        return compile_kernel(fk_solver_c_source(geometry), "fk_solve", 6, 4)
    if kind == "fk":
        return native_kernel(fk_step_program(geometry), "fk_step")
    if kind == "jphi":
        return native_kernel(rod_jacobian_program(geometry), "rod_jacobian")
    return native_kernel(regressor_program(geometry, columns, values), "regressor" if columns is None else "model_forces")


def fast_function(geometry: Geometry, kind: str, columns: Sequence[int] | None = None,
                  values: Sequence[float] | None = None) -> Callable:
    """The fastest available single-sample function of a generated program.

    ``kind`` is ``"fk"`` (:func:`fk_step_program`), ``"jphi"``
    (:func:`rod_jacobian_program`) or ``"w"`` (:func:`regressor_program` with
    ``columns`` and ``values``). Returns a native kernel's caller
    (:mod:`workbench.robot.native`: same results bit for bit, ~10 times
    faster) when a C compiler is available, else the compiled Python
    function. Each call returns a new caller with its own buffers: keep one
    per user (thread), do not share it.
    """
    cols = None if columns is None else tuple(int(c) for c in columns)
    vals = None if values is None else tuple(float(v) for v in values)
    kernel = _kernel(geometry, cols, vals, kind)
    if kernel is not None:
        return kernel.caller()
    return _compiled(geometry, cols, vals, kind)


class SampleModel:
    """Fast single-sample evaluation of the robot model with generated Python code.

    For a controller or a plant check that evaluates one sample at a time:
    warm-started forward kinematics and the regressor (or one model's forces)
    as generated straight-line code (native kernels when a C compiler is
    available, see :func:`fast_function`; compiled Python otherwise), one to
    two orders of magnitude faster than the batched numpy functions on one
    sample.

    Parameters
    ----------
    geometry : Geometry
    columns, values : sequences, optional
        A model's regressor columns and parameter values, folded into the code
        of :meth:`forces`.
    smoothing_velocity : float
        Regularisation of ``sign(dq)`` (m/s).
    """

    def __init__(self, geometry: Geometry, columns=None, values=None, smoothing_velocity: float = 1e-3):
        self.geometry = geometry
        self.constants = cf.constants(geometry)
        self.v_eps = float(smoothing_velocity)
        solver = _kernel(geometry, None, None, "fk_solve")
        self._fk_solve = solver.caller() if solver is not None else None
        # one Newton step, for the Python loop when the whole loop is not native
        self._step = fast_function(geometry, "fk") if self._fk_solve is None else None
        self._w_function = None  # the full regressor, built on first use (a larger program)
        self._tau = None if columns is None else fast_function(geometry, "w", columns, values)
        home = math.asin((geometry.rm - geometry.rb) / geometry.lr)
        self.home_phi = (home, home, home)
        self.phi = self.home_phi
        self.iterations = 0

    def forward(self, q, guess=None) -> tuple[float, float, float]:
        """Rod angles for slider positions ``q``, warm-started from the last call (or ``guess``).

        ``iterations`` then holds the Newton iterations this call took.

        Raises
        ------
        WorkspaceError
            When Newton does not converge (outside the workspace).
        """
        start = self.phi if guess is None else guess
        if self._fk_solve is not None:  # the same Newton loop in C (fk_solver_c_source)
            p0, p1, p2, it = self._fk_solve(q[0], q[1], q[2], start[0], start[1], start[2])
            if it == 0.0:
                raise cf.fk_failure(q)
            self.phi, self.iterations = (p0, p1, p2), int(it)
            return self.phi
        self.phi, self.iterations = cf.forward_kinematics_scalar(self.constants, q, start, step=self._step)
        return self.phi

    def _signs(self, dq):
        e = self.v_eps
        return tuple(max(-1.0, min(1.0, v / e)) for v in dq)

    def regressor(self, q, dq, ddq, phi=None) -> tuple:
        """The 3 x 79 regressor, flattened row by row (237 floats)."""
        phi = self.forward(q) if phi is None else phi
        if self._w_function is None:
            self._w_function = fast_function(self.geometry, "w")
        return self._w_function(*q, *phi, *dq, *ddq, *self._signs(dq))

    def forces(self, q, dq, ddq, phi=None) -> tuple[float, float, float]:
        """The model's actuator forces ``W[:, columns] @ values``."""
        if self._tau is None:
            raise ValueError("SampleModel was built without a model's columns and values")
        phi = self.forward(q) if phi is None else phi
        return self._tau(*q, *phi, *dq, *ddq, *self._signs(dq))
