"""The tracer: scalar operations recorded as single-assignment code, rendered as Python and C.

The laws of the workbench (:mod:`workbench.robot.closed_form`,
:mod:`workbench.robot.friction`, :mod:`workbench.control.laws`) are written
generic in their number type and their elementary functions (an ``ops``
namespace). Run on :class:`Var` values with a :class:`Tape` as ``ops``, they
record every operation as single-assignment code, with

* constant folding (``x*0``, ``x*1``, ``x+0``, numbers combined at trace time),
* common-subexpression elimination by hash-consing (an operation on the same
  operands is recorded once; commutative operands are ordered),
* dead-code elimination from the requested outputs.

A :class:`Program` renders the result as a Python function (compiled with
:func:`exec`), as C99 source, and counts its operations (the paper's
Table II). Both renderings do the same IEEE double operations in the same
order: ``abs``, ``exp``, ``pow``, ``sqrt``, ``sin``, ``cos`` are the C math
library's in either; ``max(a, b)`` keeps ``a`` unless ``b > a``, as
Python's :func:`max` does; ``clip1(x)`` is ``1`` above 1, ``-1`` below -1,
else ``x``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

__all__ = ["Tape", "Var", "Program", "OperationCount"]

_COMMUTATIVE = {"add", "mul"}
_UNARY = {"neg": lambda x: -x, "sin": math.sin, "cos": math.cos, "sqrt": math.sqrt, "abs": abs, "exp": math.exp,
          "clip1": lambda x: 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)}
_BINARY = {"add": lambda a, b: a + b, "sub": lambda a, b: a - b, "mul": lambda a, b: a * b,
           "div": lambda a, b: a / b, "pow": lambda a, b: a ** b, "max": max}
_PY = {"add": "{0} + {1}", "sub": "{0} - {1}", "mul": "{0} * {1}", "div": "{0} / {1}", "neg": "-{0}",
       "sin": "sin({0})", "cos": "cos({0})", "sqrt": "sqrt({0})", "abs": "abs({0})", "exp": "exp({0})",
       "pow": "pow({0}, {1})", "max": "max({0}, {1})",
       "clip1": "(1.0 if {0} > 1.0 else (-1.0 if {0} < -1.0 else {0}))"}
_C = {**_PY, "abs": "fabs({0})", "max": "({1} > {0} ? {1} : {0})",
      "clip1": "({0} > 1.0 ? 1.0 : ({0} < -1.0 ? -1.0 : {0}))"}
_FUNCTIONS = ("sin", "cos", "sqrt", "abs", "exp", "pow", "max", "clip1")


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
        if n != 2 or not isinstance(n, int):
            raise ValueError("the tracer writes integer squares as products; other powers through ops.pow")
        return self * self


def _key(x):
    return ("v", x.index) if isinstance(x, Var) else ("c", float(x))


class Tape:
    """A recording of single-assignment operations on :class:`Var` values.

    It is also the ``ops`` namespace of the generic laws: its elementary
    functions compute on numbers and record on :class:`Var` values.
    """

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

    def sin(self, x):
        """``sin(x)``."""
        return self.emit("sin", x)

    def cos(self, x):
        """``cos(x)``."""
        return self.emit("cos", x)

    def sqrt(self, x):
        """``sqrt(x)``."""
        return self.emit("sqrt", x)

    def abs(self, x):
        """``|x|``."""
        return self.emit("abs", x)

    def exp(self, x):
        """``exp(x)``."""
        return self.emit("exp", x)

    def pow(self, x, y):
        """``x ** y``."""
        return self.emit("pow", x, y)

    def max(self, x, y):
        """``max(x, y)`` as Python picks: ``x`` unless ``y > x``."""
        return self.emit("max", x, y)

    def clip1(self, x):
        """``x`` clipped to ``[-1, 1]``."""
        return self.emit("clip1", x)

    def emit(self, op: str, a, b=None):
        """Record ``op(a, b)``, folding constants and reusing identical operations."""
        av, bv = isinstance(a, Var), isinstance(b, Var)
        if op in _UNARY:
            if not av:
                return _UNARY[op](float(a))
            if op == "neg":
                src = self.ops[a.index]
                if src[0] == "neg":
                    return src[1]
        elif not av and not bv:
            return _BINARY[op](float(a), float(b))
        elif op == "add":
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
        body = tuple((i, op, a, b) for i, (op, a, b) in enumerate(self.ops) if i in live and op != "input")
        return Program(tuple(self.ops[v.index][1] for v in input_order), body, tuple(outputs), names)


@dataclass(frozen=True)
class OperationCount:
    """Arithmetic operations of a program, as the paper's Table II counts them."""

    additions: int
    multiplications: int
    functions: int

    def __add__(self, other: "OperationCount") -> "OperationCount":
        return OperationCount(self.additions + other.additions, self.multiplications + other.multiplications,
                              self.functions + other.functions)


def _c_constant(v: float) -> str:
    return repr(v) if math.isfinite(v) else "NAN"


@dataclass(frozen=True)
class Program:
    """Straight-line single-assignment code with named inputs and ordered outputs."""

    input_names: tuple[str, ...]
    body: tuple[tuple, ...]
    outputs: tuple
    names: dict

    def _ref(self, x, const) -> str:
        if isinstance(x, Var):
            return self.names.get(x.index, f"t{x.index}")
        return const(float(x))

    def count(self) -> OperationCount:
        """Additions/subtractions, multiplications/divisions and function calls.

        A negation counts as an addition (a subtraction from zero), as it
        would in the paper's count of ``+/-``.
        """
        adds = sum(1 for _, op, _, _ in self.body if op in ("add", "sub", "neg"))
        muls = sum(1 for _, op, _, _ in self.body if op in ("mul", "div"))
        funcs = sum(1 for _, op, _, _ in self.body if op in _FUNCTIONS)
        return OperationCount(adds, muls, funcs)

    def python_source(self, name: str) -> str:
        """Python source of a function ``name(*inputs) -> tuple of outputs``."""
        lines = [f"def {name}({', '.join(self.input_names)}):"]
        for i, op, a, b in self.body:
            lines.append(f"    t{i} = " + _PY[op].format(self._ref(a, repr), None if b is None else self._ref(b, repr)))
        lines.append("    return (" + ", ".join(self._ref(o, repr) for o in self.outputs) + ",)")
        return "\n".join(lines) + "\n"

    def compile(self, name: str = "generated") -> Callable:
        """The program as a Python function."""
        namespace = {"sin": math.sin, "cos": math.cos, "sqrt": math.sqrt, "exp": math.exp}
        exec(compile(self.python_source(name), f"<generated {name}>", "exec"), namespace)
        return namespace[name]

    def c_source(self, name: str, inputs: str = "in", outputs: str = "out") -> str:
        """C99 source of ``static void name(const double *in, double *out)``."""
        index = {n: k for k, n in enumerate(self.input_names)}

        def ref(x) -> str:
            if isinstance(x, Var) and x.index in self.names:
                return f"{inputs}[{index[self.names[x.index]]}]"
            return self._ref(x, _c_constant)

        lines = [f"static void {name}(const double *{inputs}, double *{outputs})", "{"]
        for i, op, a, b in self.body:
            lines.append(f"    const double t{i} = " + _C[op].format(ref(a), None if b is None else ref(b)) + ";")
        for k, o in enumerate(self.outputs):
            lines.append(f"    {outputs}[{k}] = {ref(o)};")
        lines.append("}")
        return "\n".join(lines) + "\n"
