"""The control laws PD, PD+ (eq. 13) and computed torque, written once for every number type.

``e = q - qd``, ``de = dq - dqd``, per joint gains::

    pd               tau = -(Kp e + Kd de)
    pdplus           tau = f(q, dq, ddqd) - (Kp e + Kd de)
    computed_torque  tau = f(q, dq, ddqd - (Kp e + Kd de))

with ``f(q, dq, ddq) = M(q) ddq + C(q, dq) + G(q) + F(dq)`` the model's
forces. The functions take sequences of three numbers of any type that
supports ``+ - *``: Python floats (the Python controller), or the traced
values of :class:`~workbench.robot.tracer.Tape` (the native controller
FMU's C, generated from them).
"""

from __future__ import annotations

from typing import Callable, Sequence

__all__ = ["VARIANTS", "pd_forces", "control_forces"]

#: Control laws the controller implements.
VARIANTS = ("pd", "pdplus", "computed_torque")


def pd_forces(kp: Sequence, kd: Sequence, q: Sequence, dq: Sequence, qd: Sequence, dqd: Sequence) -> list:
    """The PD terms ``Kp (q - qd) + Kd (dq - dqd)``, per joint."""
    return [kp[i] * (q[i] - qd[i]) + kd[i] * (dq[i] - dqd[i]) for i in range(3)]


def control_forces(variant: str, pd: Sequence, ddqd: Sequence, model_forces: Callable[[Sequence], Sequence]) -> list:
    """Actuator forces of a control law from its PD terms.

    Parameters
    ----------
    variant : str
        One of :data:`VARIANTS`.
    pd : sequence of 3
        :func:`pd_forces`.
    ddqd : sequence of 3
        The reference acceleration.
    model_forces : callable
        ``model_forces(ddq)``: the model's forces at the measured ``q, dq``
        and the acceleration ``ddq`` (not called for ``"pd"``).
    """
    if variant == "pd":
        return [-pd[0], -pd[1], -pd[2]]
    if variant == "pdplus":
        ff = model_forces(ddqd)
        return [ff[0] - pd[0], ff[1] - pd[1], ff[2] - pd[2]]
    if variant == "computed_torque":
        return list(model_forces([ddqd[0] - pd[0], ddqd[1] - pd[1], ddqd[2] - pd[2]]))
    raise ValueError(f"control law: one of {', '.join(VARIANTS)}, got {variant!r}")
