"""Single-sample evaluation of a dynamic model for a control step: warm-started FK, forces, friction.

A :class:`ModelEvaluator` traces, once, the model's forces at a sample
(:func:`evaluator_program`): the rigid-body and actuator columns of the
regressor (0..72) with the model's values folded in, plus the compensated
friction ``F`` (see :mod:`workbench.control.spec`): the model's linear
``Fc, Fv`` columns, or the prototype's own law
(:func:`workbench.robot.friction.compensation_forces`), or nothing. Both the
Python and the native form of the step are generated from that one trace:

* Python: forward kinematics by the generated Newton loop
  (:func:`workbench.robot.sample.fk_solver`), then the compiled program;
* native (:mod:`workbench.robot.kernels`): the generated Newton loop's C and
  the program's C in one kernel call.

Both give the same floats. Forward kinematics starts from the previous
step's rod angles and retries from the level pose
(:func:`workbench.robot.codegen.fk_newton_loop`). The Python path stays for
the cases the native call hands back: a slider outside its stroke, or FK
that converges from neither start (its error).

Everything here works on tuples of three floats: one sample per call, no
numpy in the hot path.
"""

from __future__ import annotations

from dataclasses import dataclass

from workbench.control.spec import FRICTION_LAWS, ControllerError
from workbench.errors import WorkspaceError
from workbench.robot import closed_form as cf
from workbench.robot import dynamics as dyn
from workbench.robot.codegen import fk_newton_loop, trace_model_forces
from workbench.robot.friction import compensation_forces, linear_friction, smooth_sign
from workbench.robot.dynamic_model import DynamicModel
from workbench.robot.prototype import Geometry, Prototype
from workbench.robot.sample import SampleModel
from workbench.robot.tracer import Program, Tape

__all__ = ["ModelEvaluator", "EvaluatorStats", "evaluator_program", "friction_program"]

_N_MODEL = dyn.FRICTION_SLICE.start  # columns 0..72: rigid bodies and actuators


@dataclass
class EvaluatorStats:
    """Counters of a :class:`ModelEvaluator` (running state, not a spec)."""

    evaluations: int = 0
    fk_iterations: int = 0


def _trace_friction(tape: Tape, geometry: Geometry, friction: str, model: DynamicModel, prototype, q, phi, dq) -> list:
    """Record the compensated friction at ``dq`` on ``tape``."""
    if friction == "model":
        phi_m = model.equivalent_vector()
        eps = float(model.smoothing_velocity)
        return [linear_friction(dq[i], float(phi_m[73 + 2 * i]), float(phi_m[74 + 2 * i]), eps, tape) for i in range(3)]
    if friction == "prototype":
        jac = cf.rod_angle_jacobian(cf.constants(geometry), q, phi, fn=tape) if prototype.revolute_friction else None
        return compensation_forces(prototype, dq, jac, tape)
    return [0.0, 0.0, 0.0]


def friction_program(geometry: Geometry, model: DynamicModel, friction: str, prototype: Prototype | None) -> Program:
    """Program of the compensated friction: inputs ``q0..2, phi0..2, dq0..2``, 3 outputs."""
    tape = Tape()
    q, phi, dq = tape.inputs("q", 3), tape.inputs("phi", 3), tape.inputs("dq", 3)
    return tape.program(_trace_friction(tape, geometry, friction, model, prototype, q, phi, dq), [*q, *phi, *dq])


def evaluator_program(geometry: Geometry, model: DynamicModel, friction: str, prototype: Prototype | None) -> Program:
    """Program of ``M(q) ddq + C(q, dq) + G(q) + F(dq)``: inputs ``q0..2, phi0..2, dq0..2, ddq0..2``.

    The model's rigid-body and actuator columns with its values folded in,
    then the compensated friction added joint by joint.
    """
    phi_m = model.equivalent_vector()
    terms = [(int(i), float(phi_m[i])) for i in range(_N_MODEL) if phi_m[i] != 0.0]
    eps = float(model.smoothing_velocity)
    tape = Tape()
    q, phi, dq, ddq = (tape.inputs(n, 3) for n in ("q", "phi", "dq", "ddq"))
    sg = [smooth_sign(v, eps, tape) for v in dq]
    tau = trace_model_forces(tape, geometry, q, phi, dq, ddq, sg, [c for c, _ in terms], [v for _, v in terms])
    f = _trace_friction(tape, geometry, friction, model, prototype, q, phi, dq)
    return tape.program([tau[i] + f[i] for i in range(3)], [*q, *phi, *dq, *ddq])


def _program_key(geometry, model, friction, prototype) -> tuple:
    phi = model.equivalent_vector()
    laws = (prototype.friction, prototype.revolute_friction) if friction == "prototype" else None
    return geometry, tuple(float(v) for v in phi), float(model.smoothing_velocity), friction, laws


_PROGRAMS: dict = {}  # the programs and kernels of this process, by _program_key


def _step_kernel_source(geometry: Geometry, program: Program) -> str:
    """C of ``model_step``: ``in = q0..2, dq0..2, ddq0..2, phi0..2`` (the warm start), ``out = tau0..2, phi0..2, iterations``.

    The generated Newton loop, then the evaluator's program at the rod
    angles found (iterations 0: FK converged from neither start, the
    forces are not computed).
    """
    return "\n".join([
        "#include <math.h>", "",
        fk_newton_loop(geometry).c_source("ms_fk"),
        program.c_source("ms_forces"),
        "void model_step(const double *in, double *out)", "{",
        "    double a[6], b[4], x[12], t[3];",
        "    a[0] = in[0]; a[1] = in[1]; a[2] = in[2]; a[3] = in[9]; a[4] = in[10]; a[5] = in[11];",
        "    ms_fk(a, b);",
        "    out[3] = b[0]; out[4] = b[1]; out[5] = b[2]; out[6] = b[3];",
        "    if (b[3] == 0.0) return;",
        "    x[0] = in[0]; x[1] = in[1]; x[2] = in[2]; x[3] = b[0]; x[4] = b[1]; x[5] = b[2];",
        "    x[6] = in[3]; x[7] = in[4]; x[8] = in[5]; x[9] = in[6]; x[10] = in[7]; x[11] = in[8];",
        "    ms_forces(x, t);",
        "    out[0] = t[0]; out[1] = t[1]; out[2] = t[2];",
        "}", ""])


def _compiled_step(geometry, model, friction, prototype):
    """The evaluator's program compiled to Python, and its native step kernel (None when native kernels are off)."""
    from workbench.robot.kernels import compile_kernel, native_enabled

    key = _program_key(geometry, model, friction, prototype)
    entry = _PROGRAMS.get(key)
    if entry is None:
        program = evaluator_program(geometry, model, friction, prototype)
        entry = _PROGRAMS[key] = {"program": program, "python": program.compile("model_step")}
    if native_enabled() and "kernel" not in entry:
        entry["kernel"] = compile_kernel(_step_kernel_source(geometry, entry["program"]), "model_step", 12, 7)
    return entry["python"], entry.get("kernel") if native_enabled() else None


class ModelEvaluator:
    """Fast ``M ddq + C + G + F`` of one model for one sample per call, with warm-started FK.

    Parameters
    ----------
    geometry : Geometry
    model : DynamicModel
    friction : str
        ``"none"``, ``"model"`` (the model's ``Fc, Fv`` columns) or
        ``"prototype"`` (the prototype's own law).
    prototype : Prototype, optional
        Needed for ``friction="prototype"``.
    """

    def __init__(self, geometry: Geometry, model: DynamicModel, friction: str = "model",
                 prototype: Prototype | None = None):
        if friction not in FRICTION_LAWS:
            raise ControllerError(f"controller: friction: one of {', '.join(FRICTION_LAWS)}, got {friction!r}")
        if friction == "prototype" and prototype is None:
            raise ControllerError("controller: friction: 'prototype' compensation needs the prototype")
        self.geometry = geometry
        self.model = model
        self.friction = friction
        self._sample = SampleModel(geometry)
        proto = prototype if friction == "prototype" else None
        self._prototype, self._friction = prototype, None
        self._python_step, kernel = _compiled_step(geometry, model, friction, proto)
        self._native_step = kernel.caller() if kernel is not None else None
        lo, hi = geometry.stroke
        self._stroke = (float(lo), float(hi))
        self._fk_limits = (float(lo) - 1e-9, float(hi) + 1e-9)
        self.stats = EvaluatorStats()

    def _within_stroke(self, q) -> bool:
        """All three sliders inside the stroke (1 nm of slack for round-off)."""
        low, high = self._fk_limits
        return low <= q[0] <= high and low <= q[1] <= high and low <= q[2] <= high

    @property
    def phi(self) -> tuple[float, float, float]:
        """Rod angles of the last forward kinematics (the next warm start)."""
        return self._sample.phi

    def reset(self, phi=None) -> None:
        """Forget the warm start (back to the level pose's rod angle, or ``phi``)."""
        self._sample.phi = tuple(float(p) for p in phi) if phi is not None else self._sample.home_phi

    def solve_fk(self, q) -> tuple[float, float, float]:
        """Rod angles at ``q`` by Newton-Raphson from the previous solution, else from the level pose.

        Raises
        ------
        ControllerError
            When a slider is outside its stroke or FK converges from neither start.
        """
        if not self._within_stroke(q):
            (lo, hi), (low, high) = self._stroke, self._fk_limits
            i, v = next((i, v) for i, v in enumerate(q) if not low <= v <= high)
            raise ControllerError(f"controller: forward kinematics: slider {i + 1} at q{i + 1} = {v:.6g} m "
                                  f"is outside the stroke [{lo:g}, {hi:g}] m")
        try:
            phi = self._sample.forward(q)
        except WorkspaceError as exc:
            raise ControllerError(f"controller: {exc}") from None
        self.stats.fk_iterations += self._sample.iterations
        return phi

    def friction_force(self, q, phi, dq) -> list[float]:
        """The compensated friction at velocity ``dq`` (zero for ``friction="none"``), by :func:`friction_program`."""
        if self._friction is None:
            proto = self._prototype if self.friction == "prototype" else None
            self._friction = friction_program(self.geometry, self.model, self.friction, proto).compile("friction")
        return list(self._friction(*q, *phi, *dq))

    def forces(self, q, dq, ddq, phi=None) -> list[float]:
        """``M(q) ddq + C(q, dq) + G(q) + F(dq)`` of the model: one evaluation of the generated program.

        Parameters
        ----------
        q, dq, ddq : sequences of 3 floats
        phi : sequence of 3 floats, optional
            Rod angles at ``q``; solved (warm-started) when not given.
        """
        if phi is None and self._native_step is not None and self._within_stroke(q):
            sample = self._sample
            p = sample.phi
            t0, t1, t2, p0, p1, p2, it = self._native_step(q[0], q[1], q[2], dq[0], dq[1], dq[2],
                                                          ddq[0], ddq[1], ddq[2], p[0], p[1], p[2])
            if it != 0.0:
                sample.phi, sample.iterations = (p0, p1, p2), int(it)
                self.stats.fk_iterations += sample.iterations
                self.stats.evaluations += 1
                return [t0, t1, t2]
        # no native call, outside the stroke, or no convergence: the Python path (and its errors)
        if phi is None:
            phi = self.solve_fk(q)
        t0, t1, t2 = self._python_step(q[0], q[1], q[2], phi[0], phi[1], phi[2], dq[0], dq[1], dq[2],
                                       ddq[0], ddq[1], ddq[2])
        self.stats.evaluations += 1
        return [t0, t1, t2]
