"""A Newton iteration with a fallback start, defined once and rendered as Python and C.

Forward kinematics solves the rod angles by Newton-Raphson from the previous
step's solution; when that start fails (a large jump since the last step)
it retries from the level pose. :class:`NewtonLoop` is that algorithm as
data: the traced step (a :class:`~workbench.robot.tracer.Program` with
inputs ``q0..2, x0..2`` and outputs the new ``x0..2`` and the residuals
before the step), the threshold on the residuals, the iteration limit, the
bound on an accepted solution and the fallback start. Its statements
(:data:`ATTEMPT`) are rendered as Python (:meth:`NewtonLoop.python_source`)
and as C (:meth:`NewtonLoop.c_source`), so both loops take the same branches
and return the same floats.

Each rendering defines ``name(q0, q1, q2, x0, x1, x2)`` (C: ``in`` and
``out`` arrays) returning ``x0..2, iterations`` of the first start that
converged; iterations 0: neither start converged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from workbench.robot.tracer import Program

__all__ = ["ATTEMPT", "NewtonLoop"]

#: One start of the iteration: statements ``("for", body)``, ``("step",)``,
#: ``("if", condition, body)``, ``("advance",)``, ``("return", converged)``.
ATTEMPT = (
    ("for", (
        ("step",),
        ("if", "converged", (
            ("if", "bounded", (("return", True),)),
            ("return", False),
        )),
        ("advance",),
        ("if", "not_finite", (("return", False),)),
    )),
    ("return", False),
)


@dataclass(frozen=True)
class NewtonLoop:
    """Newton's method on three unknowns, with a retry from a fixed start.

    Attributes
    ----------
    step : Program
        One step: inputs ``q0..2, x0..2``, outputs ``x_new0..2, r0..2``
        (the residuals at ``x``, before the step).
    threshold : float
        Converged when every ``|r_k| < threshold``.
    max_iter : int
        Steps per start.
    bound : float
        A converged ``x`` is accepted when every ``|x_k| < bound``.
    fallback : tuple of 3 floats or None
        The second start, tried when the first does not converge.
    """

    step: Program
    threshold: float
    max_iter: int
    bound: float
    fallback: tuple[float, float, float] | None

    def _python(self, statements, depth: int) -> list[str]:
        lim, bound, pad = repr(float(self.threshold)), repr(float(self.bound)), "    " * depth
        conditions = {
            "converged": f"abs(r0) < {lim} and abs(r1) < {lim} and abs(r2) < {lim}",
            "bounded": f"abs(x0) < {bound} and abs(x1) < {bound} and abs(x2) < {bound}",
            "not_finite": "not (isfinite(x0) and isfinite(x1) and isfinite(x2))",
        }
        lines = []
        for s in statements:
            if s[0] == "for":
                lines += [pad + f"for it in range(1, {int(self.max_iter) + 1}):", *self._python(s[1], depth + 1)]
            elif s[0] == "step":  # a division by zero in Python is a non-finite step in C: no convergence
                lines += [pad + "try:", pad + "    n0, n1, n2, r0, r1, r2 = step(q0, q1, q2, x0, x1, x2)",
                          pad + "except ZeroDivisionError:", pad + "    return (x0, x1, x2, 0.0)"]
            elif s[0] == "if":
                lines += [pad + f"if {conditions[s[1]]}:", *self._python(s[2], depth + 1)]
            elif s[0] == "advance":
                lines.append(pad + "x0, x1, x2 = n0, n1, n2")
            else:
                lines.append(pad + ("return (x0, x1, x2, float(it))" if s[1] else "return (x0, x1, x2, 0.0)"))
        return lines

    def _c(self, statements, depth: int, step: str) -> list[str]:
        lim, bound, pad = repr(float(self.threshold)), repr(float(self.bound)), "    " * depth
        conditions = {
            "converged": f"fabs(y[3]) < {lim} && fabs(y[4]) < {lim} && fabs(y[5]) < {lim}",
            "bounded": f"fabs(x[3]) < {bound} && fabs(x[4]) < {bound} && fabs(x[5]) < {bound}",
            "not_finite": "!isfinite(x[3]) || !isfinite(x[4]) || !isfinite(x[5])",
        }
        lines = []
        for s in statements:
            if s[0] == "for":
                lines += [pad + f"for (it = 1; it <= {int(self.max_iter)}; it++) {{", *self._c(s[1], depth + 1, step),
                          pad + "}"]
            elif s[0] == "step":
                lines.append(pad + f"{step}(x, y);")
            elif s[0] == "if":
                lines += [pad + f"if ({conditions[s[1]]}) {{", *self._c(s[2], depth + 1, step), pad + "}"]
            elif s[0] == "advance":
                lines.append(pad + "x[3] = y[0]; x[4] = y[1]; x[5] = y[2];")
            else:
                lines.append(pad + "out[0] = x[3]; out[1] = x[4]; out[2] = x[5]; "
                             + ("out[3] = (double)it; return;" if s[1] else "out[3] = 0.0; return;"))
        return lines

    def python_source(self, name: str) -> str:
        """Python source of ``name(q0, q1, q2, x0, x1, x2) -> (x0, x1, x2, iterations)`` (``step`` a global)."""
        lines = [f"def {name}_attempt(q0, q1, q2, x0, x1, x2):", *self._python(ATTEMPT, 1), "",
                 f"def {name}(q0, q1, q2, x0, x1, x2):", f"    out = {name}_attempt(q0, q1, q2, x0, x1, x2)"]
        if self.fallback is not None:
            f0, f1, f2 = (repr(float(v)) for v in self.fallback)
            lines += ["    if out[3] == 0.0:", f"        out = {name}_attempt(q0, q1, q2, {f0}, {f1}, {f2})"]
        lines.append("    return out")
        return "\n".join(lines) + "\n"

    def compile(self, step: Callable, name: str = "newton") -> Callable:
        """The loop as a Python function around ``step`` (the step program, compiled or native)."""
        namespace = {"step": step, "isfinite": math.isfinite}
        exec(compile(self.python_source(name), f"<generated {name}>", "exec"), namespace)
        return namespace[name]

    def c_source(self, name: str) -> str:
        """C99 of ``static void name(const double *in, double *out)``: ``in = q0..2, x0..2``, ``out = x0..2, iterations``.

        Includes the step as ``static void name_step``; needs ``<math.h>``.
        """
        step = self.step.c_source(f"{name}_step")
        attempt = [f"static void {name}_attempt(const double *q, double x0, double x1, double x2, double *out)", "{",
                   "    double x[6], y[6];", "    int it;",
                   "    x[0] = q[0]; x[1] = q[1]; x[2] = q[2]; x[3] = x0; x[4] = x1; x[5] = x2;",
                   *self._c(ATTEMPT, 1, f"{name}_step"), "}"]
        body = [f"static void {name}(const double *in, double *out)", "{",
                f"    {name}_attempt(in, in[3], in[4], in[5], out);"]
        if self.fallback is not None:
            f0, f1, f2 = (repr(float(v)) for v in self.fallback)
            body.append(f"    if (out[3] == 0.0) {name}_attempt(in, {f0}, {f1}, {f2}, out);")
        body.append("}")
        return step + "\n" + "\n".join(attempt) + "\n\n" + "\n".join(body) + "\n"
