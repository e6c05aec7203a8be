"""The description of a controller: what a user, an export or an FMU's parameters say about it (immutable).

A :class:`ControllerSpec` names the control law, its gains (or the bandwidth
and damping to design them for), the dynamic model, the friction
compensation and the prototype. It holds no state and loads nothing; the
running controller prepared from it, with the loaded model, the gains used
and the warm start of forward kinematics, is
:class:`~workbench.control.controller.Controller` (the description and its
data, as a multibody library splits a model from its data).

Control laws (``e = q - qd``, ``de = dq - dqd``, per joint gains; see
:mod:`workbench.control.laws`)::

    pd               tau = -Kp e - Kd de                        (the paper's baseline; no model)
    pdplus           tau = M(q) ddqd + C(q, dq) + G(q) + F(dq) - Kp e - Kd de          (eq. 13)
    computed_torque  tau = M(q) (ddqd - Kp e - Kd de) + C(q, dq) + G(q) + F(dq)

For ``pd`` and ``pdplus`` the gains are forces, in N/m and N s/m (the
paper's Kp = 250 N/mm is 2.5e5 N/m); for ``computed_torque`` they shape the
error dynamics ``de'' + Kd de' + Kp e = 0`` directly and are in 1/s^2 and 1/s.

Models: ``"true"`` is the prototype's own parameters
(:func:`workbench.robot.dynamic_model.true_model`), compensated by default with the
prototype's own friction law (exact, also for Stribeck and revolute
friction); a path is a model file (:func:`workbench.robot.dynamic_model.load_model`)
and a :class:`~workbench.robot.dynamic_model.DynamicModel` a loaded model, both
compensated by default with their own ``Fc, Fv`` columns.

Friction compensation ``F`` follows :data:`FRICTION_LAWS`:

* ``"model"``: the model's own linear columns ``Fc sign(dq) + Fv dq`` (an identified model);
* ``"prototype"``: the prototype's own friction law (linear, Stribeck of eq. 14,
  and the revolute Coulomb torques through ``dphi/dq``), as the plant applies it;
* ``"none"``: no compensation.

It is evaluated at the measured velocity ``dq``, as the regressor of eq. (13)
at ``(q, dq, ddqd)`` would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from workbench.control.laws import VARIANTS
from workbench.errors import WorkbenchError
from workbench.robot.dynamic_model import DynamicModel, load_model, true_model
from workbench.robot.prototype import Prototype, load_prototype

__all__ = ["VARIANTS", "FRICTION_LAWS", "ControllerError", "ControllerSpec", "as_gain_vector"]

#: Friction compensation choices (see the module docstring).
FRICTION_LAWS = ("none", "model", "prototype")


class ControllerError(WorkbenchError):
    """A controller setting is invalid, or the controller cannot compute a force."""


def as_gain_vector(value, name: str) -> tuple[float, float, float]:
    """A gain given as a scalar or 3 numbers, as 3 positive finite floats.

    Raises
    ------
    ControllerError
        When a gain is not a positive finite number.
    """
    vals: tuple[float, ...]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        vals = (float(value),) * 3
    else:
        try:
            vals = tuple(float(v) for v in value)
        except (TypeError, ValueError):
            raise ControllerError(f"controller: {name}: a positive number or 3 positive numbers, got {value!r}") from None
        if len(vals) != 3:
            raise ControllerError(f"controller: {name}: a positive number or 3 positive numbers, got {len(vals)} values")
    for i, v in enumerate(vals):
        if not (math.isfinite(v) and v > 0.0):
            raise ControllerError(f"controller: {name}{i + 1}: a positive finite gain, got {v!r}")
    return vals


@dataclass(frozen=True)
class ControllerSpec:
    """What a controller computes, as given (immutable, checked on construction).

    Attributes
    ----------
    variant : str
        One of :data:`VARIANTS`.
    kp, kd : float or 3 floats
        Gains per joint (stored as 3 floats): N/m and N s/m for
        ``pd``/``pdplus``, 1/s^2 and 1/s for ``computed_torque``; ignored
        when ``bandwidth_hz > 0``.
    model : str, DynamicModel or None
        ``"true"``, the path of a model file, or a loaded model (required
        except for ``pd``; ``pd`` uses it only for the linearised loops).
    friction : str, optional
        One of :data:`FRICTION_LAWS`; by default ``"prototype"`` for the
        ``"true"`` model and ``"model"`` for any other.
    prototype : str, Prototype or None
        ``"1"``, ``"2"``, ``"3"``, the path of a prototype file, or a loaded
        prototype: the geometry, the ``"true"`` model and the prototype's
        friction law. None: given when the controller is prepared.
    bandwidth_hz, damping : float
        Gains designed for this closed-loop bandwidth and damping ratio at
        the start pose when ``bandwidth_hz > 0``.

    Raises
    ------
    ControllerError
        For an unknown variant or friction compensation, gains that are
        not positive, a bandwidth that is not finite, a damping that is not
        positive, or a model-based variant without a model.
    """

    variant: str
    kp: tuple[float, float, float]
    kd: tuple[float, float, float]
    model: str | DynamicModel | None = None
    friction: str | None = None
    prototype: str | Prototype | None = None
    bandwidth_hz: float = 0.0
    damping: float = 1.0

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ControllerError(f"controller: variant: one of {', '.join(map(repr, VARIANTS))}, got {self.variant!r}")
        bw = self.bandwidth_hz
        if not (isinstance(bw, (int, float)) and math.isfinite(bw)):
            raise ControllerError(f"controller: bandwidth_hz: a finite number (> 0 designs the gains), got {bw!r}")
        if bw > 0:
            if not (isinstance(self.damping, (int, float)) and math.isfinite(self.damping) and self.damping > 0):
                raise ControllerError(f"controller: damping: a positive damping ratio, got {self.damping!r}")
        else:
            object.__setattr__(self, "kp", as_gain_vector(self.kp, "Kp"))
            object.__setattr__(self, "kd", as_gain_vector(self.kd, "Kd"))
        model = (self.model.strip() or "true") if isinstance(self.model, str) else self.model
        object.__setattr__(self, "model", model)
        if isinstance(self.prototype, str):
            if not self.prototype.strip():
                raise ControllerError("controller: prototype: '1', '2', '3' or the path of a prototype file, got ''")
            object.__setattr__(self, "prototype", self.prototype.strip())
        friction = self.friction
        if friction is None:
            friction = "prototype" if model == "true" else "model"
        if friction not in FRICTION_LAWS:
            raise ControllerError(f"controller: friction_compensation: one of {', '.join(FRICTION_LAWS)}, got {friction!r}")
        object.__setattr__(self, "friction", friction)
        if self.variant != "pd" and model is None:
            raise ControllerError(f"controller: model: a dynamic model for variant {self.variant!r}")

    @property
    def uses_model(self) -> bool:
        """True for the model-based laws (PD+ and computed torque)."""
        return self.variant != "pd"

    @property
    def gain_units(self) -> tuple[str, str]:
        """Units of ``kp`` and ``kd``."""
        return ("1/s^2", "1/s") if self.variant == "computed_torque" else ("N/m", "N s/m")

    def load_prototype(self) -> Prototype | None:
        """The prototype named (loaded from its file), or None when none is named.

        Raises
        ------
        ModelFileError
            For a missing or invalid prototype file.
        """
        if self.prototype is None or isinstance(self.prototype, Prototype):
            return self.prototype
        return load_prototype(self.prototype)

    def load_model(self, prototype: Prototype | None) -> DynamicModel | None:
        """The dynamic model named (``"true"``: ``prototype``'s own), or None.

        Raises
        ------
        ControllerError
            For the ``"true"`` model without a prototype.
        ModelFileError
            For a missing or invalid model file.
        """
        if self.model is None or isinstance(self.model, DynamicModel):
            return self.model
        if self.model == "true":
            if prototype is None:
                raise ControllerError("controller: model: 'true' needs the prototype whose parameters it takes")
            return true_model(prototype)
        return load_model(self.model)
