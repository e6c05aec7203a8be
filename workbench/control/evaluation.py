"""Single-sample evaluation of a dynamic model for a control step: warm-started FK, forces, friction.

A :class:`ModelEvaluator` holds a model's non-zero rigid-body and actuator
parameters (regressor columns 0..72) as plain Python floats and the last
rod angles (the warm start of forward kinematics). :meth:`ModelEvaluator.forces`
solves forward kinematics from the previous step's solution, evaluates the
model's forces once as generated straight-line code (the model's values
folded in) and returns ``W_rb(q, dq, ddq) . theta + F(dq)``, which is
``M(q) ddq + C(q, dq) + G(q) + F(dq)``. Friction ``F`` is computed apart from
the regressor (see :mod:`workbench.control.spec`): the model's linear
``Fc, Fv`` columns, or the prototype's own law, or nothing.

With a C compiler (:mod:`workbench.robot.native`) the whole evaluation is
one native call: the generated FK loop, the forces program and the friction
law as C, joined with this module's arithmetic, giving the same floats as
the Python path (the tests compare them step by step). The Python path
stays for the cases the native call hands back: a slider outside its
stroke, or FK that does not converge from the warm start (retried from the
level pose, then an error).

Everything here works on tuples of three floats: one sample per call, no
numpy in the hot path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from types import SimpleNamespace

from workbench.control.spec import FRICTION_LAWS, ControllerError
from workbench.errors import WorkspaceError
from workbench.robot import closed_form as cf
from workbench.robot.codegen import SampleModel, fast_function
from workbench.robot import dynamics as dyn
from workbench.robot.model import DynamicModel
from workbench.robot.prototype import Geometry, Prototype

__all__ = ["ModelEvaluator", "EvaluatorStats", "rod_angle_jacobian"]

rod_angle_jacobian = cf.rod_angle_jacobian

_N_MODEL = dyn.FRICTION_SLICE.start  # columns 0..72: rigid bodies and actuators


def _clip_sign(v: float, eps: float) -> float:
    x = v / eps
    return 1.0 if x > 1.0 else -1.0 if x < -1.0 else x


@dataclass
class EvaluatorStats:
    """Counters of a :class:`ModelEvaluator` (running state, not a spec)."""

    evaluations: int = 0
    fk_iterations: int = 0


def _c(v: float) -> str:
    return repr(float(v))


def _friction_c_function(ev: "ModelEvaluator", name: str) -> str:
    """C of ``static void name(const double *in, double *out)``: the compensated friction.

    ``in = q0..2, phi0..2, dq0..2``. It is :meth:`ModelEvaluator.friction_force`'s
    arithmetic, operation for operation, with the constants folded in
    (``max(|v|, eps)`` as Python's ``max`` picks, ``**`` as C ``pow``), so it
    returns the same floats; the tests compare the two.
    """
    from workbench.robot.codegen import rod_jacobian_program

    lines = []
    if ev.friction == "prototype" and ev._p_fr is not None:
        lines.append(rod_jacobian_program(ev.geometry).c_source(f"{name}_jphi"))
    lines += [f"static double {name}_clip(double v, double eps) {{ double x = v / eps; "
              "return x > 1.0 ? 1.0 : (x < -1.0 ? -1.0 : x); }",
              f"static void {name}(const double *in, double *out)", "{",
              "    const double *dq = in + 6;", "    double j[9], speed, level, dphi, torque;",
              "    (void)j; (void)speed; (void)level; (void)dphi; (void)torque;",
              "    out[0] = 0.0; out[1] = 0.0; out[2] = 0.0;"]
    if ev.friction == "model":
        for i in range(3):
            lines.append(f"    out[{i}] = {_c(ev._fc[i])} * {name}_clip(dq[{i}], {_c(ev.v_eps)}) + {_c(ev._fv[i])} * dq[{i}];")
    elif ev.friction == "prototype":
        eps = ev._p_eps
        if ev._p_model != "none":
            for i in range(3):
                lines.append(f"    level = {_c(ev._p_fc[i])};")
                if ev._p_model == "stribeck":
                    lines.append(f"    speed = {_c(eps)} > fabs(dq[{i}]) ? {_c(eps)} : fabs(dq[{i}]);")
                    lines.append(f"    level = level + ({_c(ev._p_fs[i])} - level) * exp(-(pow(speed / "
                                 f"{_c(ev._p_vs[i])}, {_c(ev._p_ds[i])})));")
                lines.append(f"    out[{i}] = level * {name}_clip(dq[{i}], {_c(eps)}) + {_c(ev._p_fv[i])} * dq[{i}];")
        if ev._p_fr is not None:
            lines.append(f"    {name}_jphi(in, j);")
            for r in range(3):
                lines.append(f"    dphi = j[{3 * r}] * dq[0] + j[{3 * r + 1}] * dq[1] + j[{3 * r + 2}] * dq[2];")
                lines.append(f"    torque = {_c(ev._p_fr[r])} * {name}_clip(dphi, {_c(ev._p_reps)});")
                for m in range(3):
                    lines.append(f"    out[{m}] += j[{3 * r + m}] * torque;")
    lines.append("}")
    return "\n".join(lines) + "\n"


_KERNEL_FIELDS = ("geometry", "friction", "v_eps", "_fc", "_fv", "_p_model", "_p_fc", "_p_fv", "_p_fs", "_p_vs",
                  "_p_ds", "_p_eps", "_p_fr", "_p_reps")


def _kernel_key(ev: "ModelEvaluator") -> tuple:
    """What the generated C of an evaluator depends on (hashable: the kernels are cached per process)."""
    return tuple(getattr(ev, name, None) for name in _KERNEL_FIELDS)


@lru_cache(maxsize=32)
def _cached_kernel(kind: str, key: tuple, columns: tuple = (), values: tuple = ()):
    """The native kernel of an evaluator's friction (``kind="friction"``) or whole step (``"step"``)."""
    spec = SimpleNamespace(**dict(zip(_KERNEL_FIELDS, key)))
    if kind == "friction":
        from workbench.robot.native import compile_kernel

        source = ("#include <math.h>\n\n" + _friction_c_function(spec, "friction") +
                  "\nvoid prototype_friction(const double *in, double *out) { friction(in, out); }\n")
        return compile_kernel(source, "prototype_friction", 9, 3)
    return _model_step_kernel(spec, list(columns), list(values))


def _native_prototype_friction(ev: "ModelEvaluator"):
    """:meth:`ModelEvaluator._prototype_friction` as a native kernel's caller, or None (no C compiler)."""
    kernel = _cached_kernel("friction", _kernel_key(ev))
    return kernel.caller() if kernel is not None else None


def _native_model_step(ev: "ModelEvaluator", columns, values):
    """The whole of :meth:`ModelEvaluator.forces` as one native kernel's caller, or None (see :func:`_model_step_kernel`)."""
    from workbench.robot.native import native_enabled

    if not native_enabled():
        return None
    kernel = _cached_kernel("step", _kernel_key(ev), tuple(int(c) for c in columns), tuple(float(v) for v in values))
    return kernel.caller() if kernel is not None else None


def _model_step_kernel(ev, columns, values):
    """The whole of :meth:`ModelEvaluator.forces` (FK, forces, friction) as one native kernel, or None.

    ``in = q0..2, dq0..2, ddq0..2, phi0..2`` (the warm start), ``out =
    tau0..2, phi0..2, iterations`` (0: FK did not converge, the caller takes
    the Python path for the retry and the error). The parts are the generated
    FK loop (:func:`~workbench.robot.codegen.fk_solver_c_source`), the
    model's forces program and :func:`_friction_c_function`, joined with the
    Python path's arithmetic (the signs ``max(-1, min(1, dq / v_eps))`` as
    Python's ``min``/``max`` pick): the same floats, as the tests check.
    """
    from workbench.robot.codegen import fk_solver_c_source, regressor_program
    from workbench.robot.native import compile_kernel

    e = _c(ev.v_eps)
    body = [
        "#include <math.h>", "",
        fk_solver_c_source(ev.geometry, "ms_fk"),
        regressor_program(ev.geometry, columns, values).c_source("ms_forces"),
        _friction_c_function(ev, "ms_friction"),
        "void model_step(const double *in, double *out)", "{",
        "    double a[6], b[4], x[15], t[3], f[9], y[3];",
        "    int i;",
        "    a[0] = in[0]; a[1] = in[1]; a[2] = in[2]; a[3] = in[9]; a[4] = in[10]; a[5] = in[11];",
        "    ms_fk(a, b);",
        "    out[3] = b[0]; out[4] = b[1]; out[5] = b[2]; out[6] = b[3];",
        "    if (b[3] == 0.0) return;",
        "    for (i = 0; i < 3; i++) {",
        "        double s = in[3 + i] / " + e + ";",
        "        s = s < 1.0 ? s : 1.0;",
        "        s = s > -1.0 ? s : -1.0;",
        "        x[i] = in[i]; x[3 + i] = b[i]; x[6 + i] = in[3 + i]; x[9 + i] = in[6 + i]; x[12 + i] = s;",
        "        f[i] = in[i]; f[3 + i] = b[i]; f[6 + i] = in[3 + i];",
        "    }",
        "    ms_forces(x, t);",
        "    ms_friction(f, y);",
        "    out[0] = t[0] + y[0]; out[1] = t[1] + y[1]; out[2] = t[2] + y[2];",
        "}",
    ]
    return compile_kernel("\n".join(body) + "\n", "model_step", 12, 7)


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
        self.constants = cf.constants(geometry)
        self.v_eps = float(model.smoothing_velocity)
        phi = model.equivalent_vector()
        terms = [(int(i), float(phi[i])) for i in range(_N_MODEL) if phi[i] != 0.0]
        # warm-started FK and the rigid-body and actuator forces as generated code
        self._sample = SampleModel(geometry, [i for i, _ in terms], [v for _, v in terms], self.v_eps)
        self._jphi = fast_function(geometry, "jphi")
        self._fc = tuple(float(v) for v in phi[73::2])
        self._fv = tuple(float(v) for v in phi[74::2])
        self._prototype = prototype
        self._native_friction = None
        if friction == "prototype":
            pf = prototype.friction
            self._p_model = pf.model
            self._p_fc = tuple(map(float, pf.Fc))
            self._p_fv = tuple(map(float, pf.Fv))
            self._p_fs = tuple(map(float, pf.Fs)) if pf.Fs is not None else None
            self._p_vs = tuple(map(float, pf.vs)) if pf.vs is not None else None
            self._p_ds = tuple(map(float, pf.ds)) if pf.ds is not None else None
            self._p_eps = float(pf.smoothing_velocity)
            rf = prototype.revolute_friction
            self._p_fr = tuple(map(float, rf.Fr)) if rf is not None else None
            self._p_reps = float(rf.smoothing_velocity) if rf is not None else 1.0
            self._native_friction = _native_prototype_friction(self)
        lo, hi = geometry.stroke
        self._stroke = (float(lo), float(hi))
        self._fk_limits = (float(lo) - 1e-9, float(hi) + 1e-9)
        self.stats = EvaluatorStats()
        # FK, forces and friction in one native call when a C compiler is available
        self._native_step = _native_model_step(self, [i for i, _ in terms], [v for _, v in terms])

    # -- kinematics ------------------------------------------------------------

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
        """Rod angles at ``q`` by Newton-Raphson from the previous solution.

        Raises
        ------
        ControllerError
            When a slider is outside its stroke or FK does not converge.
        """
        if not self._within_stroke(q):
            (lo, hi), (low, high) = self._stroke, self._fk_limits
            i, v = next((i, v) for i, v in enumerate(q) if not low <= v <= high)
            raise ControllerError(f"controller: forward kinematics: slider {i + 1} at q{i + 1} = {v:.6g} m "
                                  f"is outside the stroke [{lo:g}, {hi:g}] m")
        sample = self._sample
        try:
            phi = sample.forward(q)
        except WorkspaceError:
            try:  # a large jump since the last step: retry from the level pose
                phi = sample.forward(q, guess=sample.home_phi)
            except WorkspaceError as exc:
                raise ControllerError(f"controller: {exc}") from None
        self.stats.fk_iterations += sample.iterations
        return phi

    # -- dynamics --------------------------------------------------------------

    def friction_force(self, q, phi, dq) -> list[float]:
        """The compensated friction at velocity ``dq`` (zero for ``friction="none"``)."""
        if self.friction == "none":
            return [0.0, 0.0, 0.0]
        if self.friction == "model":
            eps, fc, fv = self.v_eps, self._fc, self._fv
            return [fc[i] * _clip_sign(dq[i], eps) + fv[i] * dq[i] for i in range(3)]
        return self._prototype_friction(q, phi, dq)

    def _prototype_friction(self, q, phi, dq) -> list[float]:
        if self._native_friction is not None:  # the same law in C, see _native_prototype_friction
            return list(self._native_friction(q[0], q[1], q[2], phi[0], phi[1], phi[2], dq[0], dq[1], dq[2]))
        eps = self._p_eps
        out = [0.0, 0.0, 0.0]
        if self._p_model != "none":
            for i in range(3):
                level = self._p_fc[i]
                if self._p_model == "stribeck":
                    speed = max(abs(dq[i]), eps)  # level frozen inside |dq| < eps (friction.stribeck_friction)
                    level = level + (self._p_fs[i] - level) * math.exp(-((speed / self._p_vs[i]) ** self._p_ds[i]))
                out[i] = level * _clip_sign(dq[i], eps) + self._p_fv[i] * dq[i]
        if self._p_fr is not None:
            j = self._jphi(q[0], q[1], q[2], phi[0], phi[1], phi[2])
            jphi = (j[0:3], j[3:6], j[6:9])
            for r in range(3):
                dphi = jphi[r][0] * dq[0] + jphi[r][1] * dq[1] + jphi[r][2] * dq[2]
                torque = self._p_fr[r] * _clip_sign(dphi, self._p_reps)
                for m in range(3):
                    out[m] += jphi[r][m] * torque
        return out

    def forces(self, q, dq, ddq, phi=None) -> list[float]:
        """``M(q) ddq + C(q, dq) + G(q) + F(dq)`` of the model: one regressor evaluation.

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
        # no native call, outside the stroke, or no convergence from the warm start: the Python path
        # (its retry from the level pose and its errors)
        if phi is None:
            phi = self.solve_fk(q)
        t0, t1, t2 = self._sample.forces(q, dq, ddq, phi)
        f = self.friction_force(q, phi, dq)
        self.stats.evaluations += 1
        return [t0 + f[0], t1 + f[1], t2 + f[2]]
