"""Controller law for the portable controller FMU: PD, PD+ (eq. 13) and computed torque, numpy only.

This module and the robot-model modules it imports are copied into the
resources of an exported controller FMU (see :mod:`workbench.fmu.export`), so
it must import nothing outside the standard library, numpy and
``workbench.robot`` / ``workbench.errors``.

It is a stand-in over the scalar closed-form model of
:mod:`workbench.robot.closed_form` until the workbench's own control laws
(``workbench/control/``) land; the exporter bundles whichever law module it
is pointed at. With ``e = q - qd`` and ``de = dq - dqd`` (per joint):

* ``pd``:              ``tau = -Kp e - Kd de``
* ``pdplus`` (eq. 13): ``tau = W(q, dq, ddqd) theta - Kp e - Kd de``
  (``= M ddqd + C(q, dq) + G + friction``)
* ``computed_torque``: ``tau = W(q, dq, ddqd - Kp e - Kd de) theta`` with
  the gains per unit mass (1/s^2 and 1/s).

``W theta`` is the model's own regressor times its parameter values; forward
kinematics (the rod angles) is solved every step by Newton-Raphson, warm
started from the previous step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from workbench.robot import closed_form as cf
from workbench.robot import geometry as geo

__all__ = ["VARIANTS", "ControllerCore", "column_unit"]

#: Control-law variants.
VARIANTS = ("pd", "pdplus", "computed_torque")

_INERTIA_UNITS = ("kg", "kg.m", "kg.m", "kg.m", "kg.m2", "kg.m2", "kg.m2", "kg.m2", "kg.m2", "kg.m2")


def column_unit(column: str) -> str:
    """SI unit (FMI unit name) of a regressor column's parameter (``m1`` -> ``kg``, ``Fv2`` -> ``N.s/m``)."""
    if column.startswith("Fc"):
        return "N"
    if column.startswith("Fv"):
        return "N.s/m"
    if column.startswith("J"):
        return "kg"
    for k, prefix in enumerate(("m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")):
        if column[: len(prefix)] == prefix and column[len(prefix):].isdigit():
            return _INERTIA_UNITS[k]
    raise ValueError(f"unknown regressor column {column!r}")


@dataclass
class ControllerCore:
    """One controller instance: a law, a model and gains, with the FK warm start as state.

    Parameters
    ----------
    variant : str
        One of :data:`VARIANTS`.
    lb, lm, lr, gravity : float
        Geometry (m, m, m, m/s^2).
    column_index : sequence of int
        Regressor column (0..78) each model parameter multiplies.
    values : sequence of float
        Model parameter values (SI).
    smoothing_velocity : float
        Regularisation of ``sign(dq)`` in the Coulomb columns (m/s).
    kp, kd : sequence of 3 floats
        Gains per joint.
    """

    variant: str
    lb: float
    lm: float
    lr: float
    gravity: float
    column_index: tuple
    values: tuple
    smoothing_velocity: float
    kp: tuple
    kd: tuple
    phi: tuple = (0.0, 0.0, 0.0)
    iterations: int = 0

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"variant: one of {', '.join(VARIANTS)}, got {self.variant!r}")
        if self.variant != "pd" and not self.values:
            raise ValueError(f"variant {self.variant}: a model with at least one parameter")
        u = geo.radial_axes()
        self._c = cf.Constants(self.lb / math.sqrt(3.0), self.lr, self.lm, self.gravity,
                               tuple(float(v) for v in u[:, 0]), tuple(float(v) for v in u[:, 1]))
        self._terms = tuple(zip(self.column_index, self.values))
        self.reset()

    def reset(self) -> None:
        """Forget the warm start (rod angles back to vertical)."""
        self.phi = (0.0, 0.0, 0.0)
        self.iterations = 0

    def _model(self, q, dq, ddq) -> tuple:
        self.phi, self.iterations = cf.forward_kinematics_scalar(self._c, q, self.phi)
        w = cf.regressor_scalar(self._c, q, self.phi, dq, ddq, self.smoothing_velocity)
        return tuple(sum(row[j] * v for j, v in self._terms) for row in w)

    def step(self, q, dq, qd, dqd, ddqd) -> tuple:
        """Actuator forces (N) for measured ``q, dq`` and the reference ``qd, dqd, ddqd``."""
        kp, kd = self.kp, self.kd
        e = [q[i] - qd[i] for i in range(3)]
        de = [dq[i] - dqd[i] for i in range(3)]
        if self.variant == "pd":
            return tuple(-kp[i] * e[i] - kd[i] * de[i] for i in range(3))
        if self.variant == "pdplus":
            f = self._model(q, dq, ddqd)
            return tuple(f[i] - kp[i] * e[i] - kd[i] * de[i] for i in range(3))
        a = [ddqd[i] - kp[i] * e[i] - kd[i] * de[i] for i in range(3)]
        return self._model(q, dq, a)
