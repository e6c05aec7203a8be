"""The immutable description of a controller: variant, gains, model and friction compensation.

Control laws (``e = q - qd``, ``de = dq - dqd``, per joint gains)::

    pd               tau = -Kp e - Kd de                        (the paper's baseline; no model)
    pdplus           tau = M(q) ddqd + C(q, dq) + G(q) + F(dq) - Kp e - Kd de          (eq. 13)
    computed_torque  tau = M(q) (ddqd - Kp e - Kd de) + C(q, dq) + G(q) + F(dq)

``F`` is the friction compensation (zero when off). For ``pd`` and ``pdplus``
the gains are forces, in N/m and N s/m (the paper's Kp = 250 N/mm is 2.5e5 N/m);
for ``computed_torque`` they shape the error dynamics ``de'' + Kd de' + Kp e = 0``
directly and are in 1/s^2 and 1/s.

Friction compensation ``F`` follows :data:`FRICTION_LAWS`:

* ``"model"``: the model's own linear columns ``Fc sign(dq) + Fv dq`` (an identified model);
* ``"prototype"``: the prototype's own friction law (linear, Stribeck of eq. 14,
  and the revolute Coulomb torques through ``dphi/dq``), as the plant applies it:
  the exact compensation, used by the model ``"true"``;
* ``"none"``: no compensation.

It is evaluated at the measured velocity ``dq``, as the regressor of eq. (13)
at ``(q, dq, ddqd)`` would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from workbench.control.laws import VARIANTS
from workbench.errors import WorkbenchError
from workbench.robot.model import DynamicModel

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
    return vals  # type: ignore[return-value]


@dataclass(frozen=True)
class ControllerSpec:
    """What a controller computes (immutable; the running state lives in :class:`~workbench.control.controller.Controller`).

    Attributes
    ----------
    variant : str
        One of :data:`VARIANTS`.
    kp, kd : tuple of 3 floats
        Gains per joint: N/m and N s/m for ``pd``/``pdplus``, 1/s^2 and 1/s for
        ``computed_torque``.
    model : DynamicModel or None
        The dynamic model of M, C, G (required except for ``pd``).
    friction : str
        Friction compensation, one of :data:`FRICTION_LAWS`; ``"prototype"``
        needs the prototype given to the controller.
    """

    variant: str
    kp: tuple[float, float, float]
    kd: tuple[float, float, float]
    model: DynamicModel | None = None
    friction: str = "model"

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ControllerError(f"controller: variant: one of {', '.join(map(repr, VARIANTS))}, got {self.variant!r}")
        object.__setattr__(self, "kp", as_gain_vector(self.kp, "Kp"))
        object.__setattr__(self, "kd", as_gain_vector(self.kd, "Kd"))
        if self.friction not in FRICTION_LAWS:
            raise ControllerError(f"controller: friction_compensation: one of {', '.join(FRICTION_LAWS)}, got {self.friction!r}")
        if self.variant != "pd" and self.model is None:
            raise ControllerError(f"controller: model: a dynamic model for variant {self.variant!r}")

    @property
    def uses_model(self) -> bool:
        """True for the model-based laws (PD+ and computed torque)."""
        return self.variant != "pd"

    @property
    def gain_units(self) -> tuple[str, str]:
        """Units of ``kp`` and ``kd``."""
        return ("1/s^2", "1/s") if self.variant == "computed_torque" else ("N/m", "N s/m")
