"""The signal plan of a run: one float64 signal vector, and per FMU the bound calls that fill it and feed from it.

Signals live in one float64 buffer ``y``: after each ``doStep`` every FMU's
needed real variables (connection sources, recorded and metric variables)
are read straight into its slice of ``y`` with one raw get; the inputs of an
FMU are gathered from ``y`` with ``numpy.take`` into a fixed buffer, scaled
(``to = gain * from + offset``) and written with one raw set (straight from
``y`` when the sources are contiguous and unscaled). Integer and boolean
signals take a slower per-value path, and integers also travel as exact
Python ints (Int64 and UInt64 values beyond 2**53 included), range-checked
into narrower inputs.

:func:`build_plan` makes a :class:`SignalPlan`; each FMU's :class:`FMUPlan`
holds its raw calls (``step``, ``read``, ``write``), which wrappers may
replace (timing, a watching process), and then :meth:`SignalPlan.bind` makes
each plan's ``put`` and ``get``, the two exchange calls the step functions of
:mod:`workbench.cosim.steps` use (the raw calls themselves where nothing is
to be done around them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from workbench.cosim.scenario_types import Connection, Scenario
from workbench.errors import FMUError
from workbench.fmi.instance import FMUInstance
from workbench.fmi.model_description import ModelInfo, VariableInfo, element_names, integer_range
from workbench.fmi.status import WARNING

__all__ = ["Gather", "SlowInput", "SlowOutput", "FMUPlan", "SignalPlan", "build_plan", "needed_variables",
           "signal_count"]


@dataclass(eq=False, slots=True)
class Gather:
    """How an FMU's real inputs come from the signal vector: ``u = gain * y[idx] + offset``.

    Attributes
    ----------
    idx : numpy.ndarray
        Positions of the sources in ``y`` (in the inputs' value-reference order).
    u : numpy.ndarray
        The input buffer the writer sends (unused when ``direct``).
    gain, offset : numpy.ndarray
    scaled : bool
        Some gain is not 1 or some offset not 0.
    direct : bool
        The sources are contiguous in ``y`` and unscaled: the writer sends that slice of ``y`` itself.
    """

    idx: np.ndarray
    u: np.ndarray
    gain: np.ndarray
    offset: np.ndarray
    scaled: bool
    direct: bool


@dataclass(frozen=True, slots=True)
class SlowInput:
    """An integer or boolean input, set value by value from ``y[index]`` (exact ints from the plan's ``yi``)."""

    variable: VariableInfo
    index: int
    connection: Connection


@dataclass(frozen=True, slots=True)
class SlowOutput:
    """An integer or boolean output, read value by value into ``y[index]``; ``column``: its exact-int column or None."""

    variable: VariableInfo
    index: int
    column: int | None


@dataclass(eq=False, slots=True)
class FMUPlan:
    """Everything the step loop does with one FMU.

    Attributes
    ----------
    instance : FMUInstance
    step : callable
        ``step(t, h, 1) -> status``: the raw doStep.
    read : callable or None
        ``read() -> status``: the raw get of the FMU's real signals into its slice of ``y``.
    write : callable or None
        ``write() -> status``: the raw set of its real inputs.
    gather : Gather or None
        Where the real inputs come from.
    slow_in, slow_out : tuple
        Its integer and boolean inputs (:class:`SlowInput`) and outputs (:class:`SlowOutput`).
    put, get : callable or None
        Made by :meth:`SignalPlan.bind`: ``put() -> status`` sets every input (real and slow) from
        ``y``, ``get() -> status`` gets every needed output into ``y``; the status is the real
        set's or get's, for the caller to check (see :mod:`workbench.cosim.steps`). None when there
        is nothing to do.
    gets : int
        How many times ``get`` read the slow outputs since the count was reset (exact integers are
        recorded on the ``record_every`` grid of it).
    """

    instance: FMUInstance
    step: Callable[[float, float, int], int]
    read: Callable[[], int] | None = None
    write: Callable[[], int] | None = None
    gather: Gather | None = None
    slow_in: tuple[SlowInput, ...] = ()
    slow_out: tuple[SlowOutput, ...] = ()
    put: Callable[[], int] | None = None
    get: Callable[[], int] | None = None
    gets: int = 0


class SignalPlan:
    """The signal vector of a run and the :class:`FMUPlan` of each FMU, in sweep order.

    Attributes
    ----------
    y : numpy.ndarray
        Every needed signal, then one constant 1.0 that marks a recorded row as written.
    yi : dict of int to int
        Exact values of the integer signals, by position in ``y``.
    index : dict of str to int
        ``"fmu.var"`` -> position in ``y``.
    plans : list of FMUPlan
    exact_names : tuple of str
        The recorded integer variables (exact columns).
    exact_rows : numpy.ndarray or None
        Object array (points, exact columns) the run records exact integers into; None: not recording.
    record_every : int
    """

    def __init__(self, scenario: Scenario, y: np.ndarray, index: dict[str, int], plans: list[FMUPlan],
                 exact_names: tuple[str, ...]):
        self.scenario = scenario
        self.y, self.index, self.plans, self.exact_names = y, index, plans, exact_names
        self.yi: dict[int, int] = {}
        self.exact_rows: np.ndarray | None = None
        self.record_every = scenario.record_every

    def bind(self) -> None:
        """Make every plan's ``put`` and ``get`` from its (possibly wrapped) raw calls."""
        for p in self.plans:
            p.put = self.inputs_setter(p)
            p.get = self.outputs_getter(p)

    def inputs_setter(self, p: FMUPlan) -> Callable[[], int] | None:
        """The call that sets every input of ``p`` from ``y`` once and returns the real set's status.

        The raw writer itself when the real inputs are read straight from ``y``
        and there are no integer or boolean inputs; None when there are no inputs.
        """
        write, g, slow = p.write, p.gather, p.slow_in
        if not slow and (write is None or g is None or g.direct):
            return write
        take = self.y.take  # the bound method: no Python-level dispatch of np.take
        mul, add = np.multiply, np.add
        gathered = g is not None and not g.direct
        idx, u = (g.idx, g.u) if gathered else (None, None)
        scaled = g is not None and g.scaled
        gain, offset = (g.gain, g.offset) if g is not None else (None, None)
        set_slow = self.set_slow

        def put() -> int:
            st = 0
            if write is not None:
                if idx is not None:
                    take(idx, None, u)  # y[idx] into u
                    if scaled:
                        mul(u, gain, out=u)
                        add(u, offset, out=u)
                st = write()
                if st > WARNING:
                    return st
            if slow:
                set_slow(p)
            return st

        return put

    def outputs_getter(self, p: FMUPlan) -> Callable[[], int] | None:
        """The call that gets every needed output of ``p`` into ``y`` once and returns the real get's status.

        The raw reader itself when there are no integer or boolean outputs; None when nothing is needed.
        """
        read, slow = p.read, p.slow_out
        if not slow:
            return read
        get_slow = self.get_slow

        def get() -> int:
            st = 0
            if read is not None:
                st = read()
                if st > WARNING:
                    return st
            get_slow(p)
            return st

        return get

    def set_slow(self, p: FMUPlan) -> None:
        """Set the integer and boolean inputs of ``p``; an integer outside its input's range fails the run."""
        y, yi = self.y, self.yi
        for s in p.slow_in:
            v = s.variable
            if v.kind == "integer":
                value = yi[s.index] if s.index in yi else int(y[s.index])
                lo, hi = integer_range(v.type)
                if not lo <= value <= hi:
                    c = s.connection
                    raise FMUError(f"{self.scenario.path}: {c.key}: {c.src} = {value} is outside the range of "
                                   f"{v.type} input {c.dst} ({lo} .. {hi})")
                p.instance.set_integer([v.value_reference], [value])
            else:
                p.instance.set_boolean([v.value_reference], [bool(y[s.index])])

    def get_slow(self, p: FMUPlan) -> None:
        """Get the integer and boolean outputs of ``p``; record exact integers on the ``record_every`` grid."""
        y, yi = self.y, self.yi
        for s in p.slow_out:
            value = p.instance.get(s.variable)
            y[s.index] = float(value)
            if s.variable.kind == "integer":
                yi[s.index] = int(value)
        rows = self.exact_rows
        if rows is not None and any(s.column is not None for s in p.slow_out):
            p.gets += 1
            if p.gets % self.record_every == 0:
                row = p.gets // self.record_every
                if row < len(rows):
                    for s in p.slow_out:
                        if s.column is not None:
                            rows[row, s.column] = yi[s.index]

    def record_exact(self, row: int) -> None:
        """Write the current exact integer values into row ``row`` of :attr:`exact_rows`."""
        if self.exact_rows is not None:
            for p in self.plans:
                for s in p.slow_out:
                    if s.column is not None:
                        self.exact_rows[row, s.column] = self.yi[s.index]


def _base(models: Mapping[str, ModelInfo], fmu: str, var: str) -> tuple[VariableInfo, int | None]:
    """The variable ``var`` names in FMU ``fmu``, and its element offset (None: the whole variable)."""
    found = models[fmu].lookup(var)
    if found is None:  # checked before (check_against_models)
        raise KeyError(f"{fmu}.{var}")
    return found


def needed_variables(scenario: Scenario, models: Mapping[str, ModelInfo],
                     record_names: tuple[str, ...]) -> dict[str, list[VariableInfo]]:
    """Per FMU, the variables it delivers into ``y`` (connection sources, recorded variables), each once.

    An array is needed whole when any of its elements is (FMI 3 gets an array as a whole).
    """
    needed: dict[str, list[VariableInfo]] = {s.name: [] for s in scenario.fmus}

    def need(fmu: str, var: str) -> None:
        v = _base(models, fmu, var)[0]
        if v not in needed[fmu]:
            needed[fmu].append(v)

    for c in scenario.connections:
        need(c.src_fmu, c.src_var)
    for ref in record_names:
        f, _, v = ref.partition(".")
        need(f, v)
    return needed


def signal_count(scenario: Scenario, models: Mapping[str, ModelInfo], record_names: tuple[str, ...]) -> int:
    """Number of values in the signal vector of :func:`build_plan` (its last, constant 1.0 not counted)."""
    return sum(v.size for vs in needed_variables(scenario, models, record_names).values() for v in vs)


def _chain(first: Callable[[], int] | None, second: Callable[[], int]) -> Callable[[], int]:
    """One raw call of two (the scalar one, then the arrays'): the worse status, the second skipped after a failure."""
    if first is None:
        return second

    def both() -> int:
        st = first()
        if st > WARNING:
            return st
        return max(st, second())

    return both


def _start_values(v: VariableInfo) -> np.ndarray:
    """An array's start values (row major), zeros where the model description gives none."""
    out = np.zeros(v.size)
    if v.start is not None:
        items = v.start.split() if isinstance(v.start, str) else list(v.start)
        if len(items) == v.size:
            out[:] = [float(x) for x in items]
    return out


def _array_writer(inst: FMUInstance, arrays: list[VariableInfo], sources: np.ndarray, targets: np.ndarray,
                  gain: np.ndarray, offset: np.ndarray, y: np.ndarray) -> Callable[[], int]:
    """The raw call that sets an FMU's Float64 array inputs: ``buf[targets] = gain * y[sources] + offset``, then one set.

    ``buf`` holds every element of those arrays; the unconnected ones keep their start values.
    """
    buf = np.concatenate([_start_values(v) for v in arrays])
    raw = inst.fast_path().array_writer([v.value_reference for v in arrays], buf)
    take = y.take
    scaled = bool(np.any(gain != 1.0) or np.any(offset != 0.0))
    if not scaled and targets.size == buf.size and bool(np.all(targets == np.arange(buf.size))):
        def write_all() -> int:  # every element connected, in order, unscaled: straight into the buffer
            take(sources, None, buf)
            return raw()

        write_all.keep = (buf,)  # type: ignore[attr-defined]
        return write_all
    tmp = np.zeros(sources.size)
    mul, add, put = np.multiply, np.add, np.put

    def write() -> int:
        take(sources, None, tmp)
        if scaled:
            mul(tmp, gain, out=tmp)
            add(tmp, offset, out=tmp)
        put(buf, targets, tmp)
        return raw()

    write.keep = (buf,)  # type: ignore[attr-defined]
    return write


def build_plan(scenario: Scenario, models: Mapping[str, ModelInfo], instances: Mapping[str, FMUInstance],
               record_names: tuple[str, ...]) -> SignalPlan:
    """The :class:`SignalPlan` of instantiated FMUs: the signal vector's layout and each FMU's raw calls.

    Parameters
    ----------
    scenario : Scenario
    models : mapping of str to ModelInfo
    instances : mapping of str to FMUInstance
        Instantiated, one per FMU of the scenario.
    record_names : tuple of str
        The recorded ``"fmu.var"`` (see :func:`~workbench.cosim.check.expand_record`).

    Notes
    -----
    Per FMU, ``y`` holds its scalar real signals, then its FMI 3 Float64 arrays (each whole, row major;
    ``index`` names their elements ``fmu.y[1]``, ...), read by a second raw get of their own; integer and
    boolean signals of every FMU come after. Array inputs are set whole by a raw set of their own, from
    a buffer of their elements gathered from ``y``. An FMU without arrays has the calls it had before.
    """
    sc = scenario
    needed = needed_variables(sc, models, record_names)
    n_values = sum(v.size for vs in needed.values() for v in vs)
    y = np.zeros(n_values + 1)
    y[-1] = 1.0
    index: dict[str, int] = {}
    off = 0
    plans: list[FMUPlan] = []
    for spec in sc.fmus:
        inst = instances[spec.name]
        fast = inst.fast_path()
        reals = [v for v in needed[spec.name] if v.kind == "real" and not v.array]
        read = fast.real_reader([v.value_reference for v in reals], y[off:off + len(reals)]) if reals else None
        for j, v in enumerate(reals):
            index[f"{spec.name}.{v.name}"] = off + j
        off += len(reals)
        arrays = [v for v in needed[spec.name] if v.array]
        if arrays:  # the FMU's arrays after its scalar reals, read by one get of their own
            size = sum(v.size for v in arrays)
            read = _chain(read, fast.array_reader([v.value_reference for v in arrays], y[off:off + size]))
            for v in arrays:
                for j, n in enumerate(element_names(v)):
                    index[f"{spec.name}.{n}"] = off + j
                off += v.size
        plans.append(FMUPlan(instance=inst, step=fast.stepper(), read=read))
    # integer signals also travel as exact Python ints: the recorded ones have exact columns
    exact_names = tuple(n for n in record_names if _base(models, n.partition(".")[0],
                                                         n.partition(".")[2])[0].kind == "integer")
    for spec, p in zip(sc.fmus, plans):  # slow (integer / boolean) outputs after the reals
        slow = []
        for v in needed[spec.name]:
            if v.kind == "real" or v.array:
                continue
            ref = f"{spec.name}.{v.name}"
            index[ref] = off
            slow.append(SlowOutput(v, off, exact_names.index(ref) if ref in exact_names else None))
            off += 1
        p.slow_out = tuple(slow)
    for spec, p in zip(sc.fmus, plans):  # inputs
        model = models[spec.name]
        conns = [c for c in sc.connections if c.dst_fmu == spec.name]
        to_array = [c for c in conns if _base(models, spec.name, c.dst_var)[0].array]
        conns = [c for c in conns if c not in to_array]
        # in value-reference order: usually the FMU's own declaration order, which
        # lets a slave store a run of consecutive inputs at once
        real_in = sorted((c for c in conns if model.variable(c.dst_var).kind == "real"),
                         key=lambda c: model.variable(c.dst_var).value_reference)
        p.slow_in = tuple(SlowInput(model.variable(c.dst_var), index[c.src], c) for c in conns
                          if model.variable(c.dst_var).kind != "real")
        if real_in:
            idx = np.array([index[c.src] for c in real_in], dtype=np.intp)
            gain = np.array([c.gain for c in real_in])
            offset = np.array([c.offset for c in real_in])
            scaled = bool(np.any(gain != 1.0) or np.any(offset != 0.0))
            i0 = int(idx[0])
            direct = not scaled and bool(np.all(idx == np.arange(i0, i0 + len(real_in))))
            p.gather = Gather(idx=idx, u=np.zeros(len(real_in)), gain=gain, offset=offset, scaled=scaled,
                              direct=direct)
            vrs = [model.variable(c.dst_var).value_reference for c in real_in]
            # contiguous, unscaled sources: set the inputs straight from y (no gather)
            p.write = p.instance.fast_path().real_writer(vrs, y[i0:i0 + len(real_in)] if direct else p.gather.u)
        if to_array:  # array inputs: their own gather and set, after the scalar ones
            arrays = sorted({_base(models, spec.name, c.dst_var)[0] for c in to_array},
                            key=lambda v: v.value_reference)
            start = {}
            at = 0
            for v in arrays:
                start[v.name] = at
                at += v.size
            src, dst, gains, offsets = [], [], [], []
            for c in to_array:
                d, d_el = _base(models, spec.name, c.dst_var)
                s_var, s_el = _base(models, c.src_fmu, c.src_var)
                if d_el is None:  # whole array to whole array, element by element
                    src += [index[f"{c.src_fmu}.{n}"] for n in element_names(s_var)]
                    dst += [start[d.name] + j for j in range(d.size)]
                    k = d.size
                else:
                    src.append(index[c.src])
                    dst.append(start[d.name] + d_el)
                    k = 1
                gains += [c.gain] * k
                offsets += [c.offset] * k
            order = np.argsort(dst, kind="stable")
            p.write = _chain(p.write, _array_writer(p.instance, arrays, np.array(src, dtype=np.intp)[order],
                                                    np.array(dst, dtype=np.intp)[order], np.array(gains)[order],
                                                    np.array(offsets)[order], y))
    return SignalPlan(sc, y, index, plans, exact_names)
