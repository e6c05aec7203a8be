"""Single-sample evaluation of the robot model: the generated programs as the fastest callables at hand.

For a controller or a plant check that evaluates one sample at a time, the
batched numpy functions' per-call overhead dominates. :func:`fast_function`
gives a generated program (:mod:`workbench.robot.codegen`) as a native
kernel's caller when native kernels are on (:mod:`workbench.robot.kernels`),
else as compiled Python; both compute the same floats.
:class:`SampleModel` joins them into warm-started forward kinematics (the
generated Newton loop with its retry from the level pose) and a model's
forces.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable, Sequence

from workbench.robot import closed_form as cf
from workbench.robot.codegen import fk_newton_loop, fk_step_program, home_rod_angle, regressor_program, rod_jacobian_program
from workbench.robot.friction import smooth_sign
from workbench.robot.numbers import FLOAT
from workbench.robot.prototype import Geometry

__all__ = ["fast_function", "fk_solver", "SampleModel"]


@lru_cache(maxsize=16)
def _compiled(geometry: Geometry, columns, values, kind: str):
    if kind == "fk":
        return fk_step_program(geometry).compile("fk_step")
    if kind == "jphi":
        return rod_jacobian_program(geometry).compile("rod_jacobian")
    return regressor_program(geometry, columns, values).compile("regressor")


def _kernel(geometry: Geometry, columns, values, kind: str):
    """The native kernel of a program, or None (native kernels off, or no compiler)."""
    from workbench.robot.kernels import native_enabled

    return _native_kernel(geometry, columns, values, kind) if native_enabled() else None


@lru_cache(maxsize=64)
def _native_kernel(geometry: Geometry, columns, values, kind: str):
    from workbench.robot.kernels import compile_kernel, native_kernel

    if kind == "fk_solve":
        source = "#include <math.h>\n\n" + fk_newton_loop(geometry).c_source("fk_loop") + (
            "\nvoid fk_solve(const double *in, double *out) { fk_loop(in, out); }\n")
        return compile_kernel(source, "fk_solve", 6, 4)
    if kind == "fk":
        return native_kernel(fk_step_program(geometry), "fk_step")
    if kind == "jphi":
        return native_kernel(rod_jacobian_program(geometry), "rod_jacobian")
    return native_kernel(regressor_program(geometry, columns, values), "regressor" if columns is None else "model_forces")


def fast_function(geometry: Geometry, kind: str, columns: Sequence[int] | None = None,
                  values: Sequence[float] | None = None) -> Callable:
    """The fastest available single-sample function of a generated program.

    ``kind`` is ``"fk"`` (:func:`~workbench.robot.codegen.fk_step_program`),
    ``"jphi"`` (:func:`~workbench.robot.codegen.rod_jacobian_program`) or
    ``"w"`` (:func:`~workbench.robot.codegen.regressor_program` with
    ``columns`` and ``values``). Returns a native kernel's caller (the same
    results bit for bit) when native kernels are on, else the compiled
    Python function. Each call returns a new caller with its own buffers:
    keep one per user (thread), do not share it.
    """
    cols = None if columns is None else tuple(int(c) for c in columns)
    vals = None if values is None else tuple(float(v) for v in values)
    kernel = _kernel(geometry, cols, vals, kind)
    if kernel is not None:
        return kernel.caller()
    return _compiled(geometry, cols, vals, kind)


def fk_solver(geometry: Geometry) -> Callable:
    """Forward kinematics ``f(q0, q1, q2, phi0, phi1, phi2) -> (phi0, phi1, phi2, iterations)``.

    :func:`~workbench.robot.codegen.fk_newton_loop`: from the given start,
    then from the level pose; iterations 0 when neither converged. The
    native loop when native kernels are on, else the generated Python loop
    around the fastest Newton step.
    """
    kernel = _kernel(geometry, None, None, "fk_solve")
    if kernel is not None:
        return kernel.caller()
    return fk_newton_loop(geometry).compile(fast_function(geometry, "fk"), "fk_solve")


class SampleModel:
    """Warm-started forward kinematics and a model's forces for one sample per call.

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
        self.v_eps = float(smoothing_velocity)
        self._fk_solve = fk_solver(geometry)
        self._w_function = None  # the full regressor, built on first use (a larger program)
        self._tau = None if columns is None else fast_function(geometry, "w", columns, values)
        home = home_rod_angle(geometry)
        self.home_phi = (home, home, home)
        self.phi = self.home_phi
        self.iterations = 0

    def forward(self, q, guess=None) -> tuple[float, float, float]:
        """Rod angles for slider positions ``q``, from the last call's (or ``guess``), else from the level pose.

        ``iterations`` then holds the Newton iterations of the start that converged.

        Raises
        ------
        WorkspaceError
            When Newton converges from neither start (outside the workspace).
        """
        start = self.phi if guess is None else guess
        p0, p1, p2, it = self._fk_solve(q[0], q[1], q[2], start[0], start[1], start[2])
        if it == 0.0:
            raise cf.fk_failure(q)
        self.phi, self.iterations = (p0, p1, p2), int(it)
        return self.phi

    def _signs(self, dq):
        e = self.v_eps
        return tuple(smooth_sign(v, e, FLOAT) for v in dq)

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
