"""Single-sample evaluation of a dynamic model for a control step: warm-started FK, forces, friction.

A :class:`ModelEvaluator` holds a model's non-zero rigid-body and actuator
parameters (regressor columns 0..72) as plain Python floats and the last
rod angles (the warm start of forward kinematics). :meth:`ModelEvaluator.forces`
solves forward kinematics from the previous step's solution, evaluates the
model's forces once as generated straight-line code
(:func:`workbench.robot.codegen.fast_function`: the model's values folded
in, as a native kernel when a C compiler is available) and returns ``W_rb(q, dq, ddq) . theta + F(dq)``, which is
``M(q) ddq + C(q, dq) + G(q) + F(dq)``. Friction ``F`` is computed apart from
the regressor (see :mod:`workbench.control.spec`): the model's linear
``Fc, Fv`` columns, or the prototype's own law, or nothing.

Everything here works on tuples of three floats: one sample per call, no
numpy in the hot path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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


def _native_prototype_friction(ev: "ModelEvaluator"):
    """:meth:`ModelEvaluator._prototype_friction` as a native kernel, or None (no C compiler).

    The C code is that method's arithmetic, operation for operation, with
    the prototype's constants folded in (``max(|v|, eps)`` as Python's
    ``max`` picks, ``**`` as C ``pow``), so it returns the same floats; the
    tests compare the two.
    """
    from workbench.robot.codegen import rod_jacobian_program
    from workbench.robot.native import compile_kernel

    def c(v: float) -> str:
        return repr(float(v))

    lines = ["#include <math.h>", "", rod_jacobian_program(ev.geometry).c_source("jphi"),
             "static double clip_sign(double v, double eps) { double x = v / eps; "
             "return x > 1.0 ? 1.0 : (x < -1.0 ? -1.0 : x); }",
             "void prototype_friction(const double *in, double *out)", "{",
             "    const double *dq = in + 6;", "    double j[9], speed, level, dphi, torque;",
             "    out[0] = 0.0; out[1] = 0.0; out[2] = 0.0;"]
    eps = ev._p_eps
    if ev._p_model != "none":
        for i in range(3):
            lines.append(f"    level = {c(ev._p_fc[i])};")
            if ev._p_model == "stribeck":
                lines.append(f"    speed = {c(eps)} > fabs(dq[{i}]) ? {c(eps)} : fabs(dq[{i}]);")
                lines.append(f"    level = level + ({c(ev._p_fs[i])} - level) * exp(-(pow(speed / {c(ev._p_vs[i])}, "
                             f"{c(ev._p_ds[i])})));")
            lines.append(f"    out[{i}] = level * clip_sign(dq[{i}], {c(eps)}) + {c(ev._p_fv[i])} * dq[{i}];")
    if ev._p_fr is not None:
        lines.append("    jphi(in, j);")
        for r in range(3):
            lines.append(f"    dphi = j[{3 * r}] * dq[0] + j[{3 * r + 1}] * dq[1] + j[{3 * r + 2}] * dq[2];")
            lines.append(f"    torque = {c(ev._p_fr[r])} * clip_sign(dphi, {c(ev._p_reps)});")
            for m in range(3):
                lines.append(f"    out[{m}] += j[{3 * r + m}] * torque;")
    lines.append("}")
    kernel = compile_kernel("\n".join(lines) + "\n", "prototype_friction", 9, 3)
    return kernel.caller() if kernel is not None else None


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
        self.stats = EvaluatorStats()

    # -- kinematics ------------------------------------------------------------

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
        lo, hi = self._stroke
        for i, v in enumerate(q):
            if not (lo - 1e-9 <= v <= hi + 1e-9):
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
        if phi is None:
            phi = self.solve_fk(q)
        t0, t1, t2 = self._sample.forces(q, dq, ddq, phi)
        f = self.friction_force(q, phi, dq)
        self.stats.evaluations += 1
        return [t0 + f[0], t1 + f[1], t2 + f[2]]
