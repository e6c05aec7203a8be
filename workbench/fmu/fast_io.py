"""Fast real-variable access for the workbench's pythonfmu slaves: get/set without per-call type checks.

pythonfmu 0.7's ``get_real``/``set_real`` look every value reference up and
check its type with ``isinstance`` on each call; a co-simulation calls them
every communication step, where that costs tens of microseconds per FMU.
:class:`FastRealMixin` binds the getters and setters of the Real variables
once, at the first call, and keeps pythonfmu's behaviour (``float`` of the
getter's value; other variables go through pythonfmu, which raises as before).
Mix it in before ``Fmi2Slave``.
"""

from __future__ import annotations

from pythonfmu import Real

__all__ = ["FastRealMixin"]


class FastRealMixin:
    """``get_real``/``set_real`` through getters and setters bound once per instance."""

    _real_getters: dict | None = None
    _real_setters: dict | None = None

    def _bind_reals(self) -> None:
        reals = {vr: var for vr, var in self.vars.items() if isinstance(var, Real)}
        self._real_getters = {vr: var.getter for vr, var in reals.items()}
        self._real_setters = {vr: var.setter for vr, var in reals.items() if var.setter is not None}

    def get_real(self, vrs):
        getters = self._real_getters
        if getters is None:
            self._bind_reals()
            getters = self._real_getters
        try:
            return [float(getters[vr]()) for vr in vrs]
        except KeyError:  # not a Real: pythonfmu's own path and its error
            return super().get_real(vrs)

    def set_real(self, vrs, values):
        setters = self._real_setters
        if setters is None:
            self._bind_reals()
            setters = self._real_setters
        try:
            bound = [setters[vr] for vr in vrs]
        except KeyError:
            return super().set_real(vrs, values)
        for setter, value in zip(bound, values):
            setter(value)
