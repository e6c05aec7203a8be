"""Fast real-variable access for the workbench's pythonfmu slaves: get/set without per-call type checks.

pythonfmu 0.7's ``get_real``/``set_real`` look every value reference up and
check its type with ``isinstance`` on each call; a co-simulation calls them
every communication step, where that costs tens of microseconds per FMU.
:class:`FastRealMixin` binds the getters and setters of the Real variables
once and keeps, per distinct list of value references a master passes (a
master passes the same lists every step), a plan of the bound calls. A
slave that keeps some Real variables in one Python list can declare
``_real_store = (the_list, {value_reference: index})``: a ``set_real`` on
those variables is then plain item assignment, with no call per value;
likewise ``_real_outputs`` for outputs kept as floats in one list (read by
index; the slave updates that list in place). Outputs of that list that are
costly and computed only when read declare ``_lazy_outputs = (indices,
refresh)``: a read that includes any of those indices calls ``refresh()``
first (the slave's getters of them must bring them up to date as well).
pythonfmu's behaviour is kept (getters' values as floats; any other
variable goes through pythonfmu, which raises as before). Mix it in before
``Fmi2Slave``.
"""

from __future__ import annotations

from pythonfmu import Real

__all__ = ["FastRealMixin"]


class FastRealMixin:
    """``get_real``/``set_real`` through getters and setters bound once, planned per value-reference list."""

    _real_getters: dict | None = None
    _real_setters: dict | None = None
    _real_store: tuple | None = None  # (list, {vr: index}) of inputs kept in one list, set by the slave
    _real_outputs: tuple | None = None  # (list, {vr: index}) of outputs kept in one list, set by the slave
    _lazy_outputs: tuple | None = None  # (indices into that list, refresh callable), set by the slave
    _get_plans: dict | None = None
    _set_plans: dict | None = None

    def _bind_reals(self) -> None:
        reals = {vr: var for vr, var in self.vars.items() if isinstance(var, Real)}
        self._real_getters = {vr: var.getter for vr, var in reals.items()}
        self._real_setters = {vr: var.setter for vr, var in reals.items() if var.setter is not None}
        self._get_plans = {}
        self._set_plans = {}

    def _refresh_for(self, store, sources):
        """The slave's refresh of its lazy outputs when a read from the kept list includes one, else None."""
        if store is None or self._lazy_outputs is None:
            return None  # getters bring their own values up to date
        lazy, refresh = self._lazy_outputs
        read = range(len(store))[sources] if sources.__class__ is slice else sources
        return refresh if any(k in lazy for k in read) else None

    def get_real(self, vrs):
        if self._get_plans is None:
            self._bind_reals()
        key = tuple(vrs)
        plan = self._get_plans.get(key)
        if plan is None:
            plan = _plan(key, self._real_outputs, self._real_getters)
            if plan is None:  # not a Real: pythonfmu's own path and its error
                return super().get_real(vrs)
            plan = self._get_plans[key] = (*plan, self._refresh_for(*plan))
        store, sources, refresh = plan
        if refresh is not None:
            refresh()
        if store is not None:
            if sources.__class__ is slice:
                return store[sources]
            return [store[k] for k in sources]
        return [float(g()) for g in sources]

    def set_real(self, vrs, values):
        if self._set_plans is None:
            self._bind_reals()
        key = tuple(vrs)
        plan = self._set_plans.get(key)
        if plan is None:
            plan = _plan(key, self._real_store, self._real_setters)
            if plan is None:  # not a settable Real: pythonfmu's own path and its error
                return super().set_real(vrs, values)
            self._set_plans[key] = plan
        store, targets = plan
        if store is not None:
            if targets.__class__ is slice:
                store[targets] = values
                return
            for k, value in zip(targets, values):
                store[k] = value
        else:
            for setter, value in zip(targets, values):
                setter(value)


def _plan(key: tuple, kept: tuple | None, bound: dict) -> tuple | None:
    """The plan for one list of value references.

    ``(list, indices)`` when all are in the kept list ``kept = (list, {vr:
    index})`` (``indices`` a slice when they are consecutive, as when a
    master passes them in declaration order: one slice copy instead of a
    loop), else ``(None, getters or setters)`` when all have a bound one,
    else None (pythonfmu's path).
    """
    if kept is not None:
        store, index = kept
        if all(vr in index for vr in key):
            ks = [index[vr] for vr in key]
            if ks and ks == list(range(ks[0], ks[0] + len(ks))):
                return store, slice(ks[0], ks[0] + len(ks))
            return store, ks
    if not all(vr in bound for vr in key):
        return None
    return None, [bound[vr] for vr in key]
