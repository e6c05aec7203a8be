"""A thin snake_case layer over fmpy's low-level FMI 2.0 / 3.0 co-simulation API.

:func:`read_model` turns a ``.fmu`` into an immutable :class:`ModelInfo` with
typed :class:`VariableInfo` entries; :class:`FMUInstance` loads, instantiates
and drives one instance of it. Every FMI call that returns ``discard``,
``error`` or ``fatal`` raises :class:`~workbench.errors.FMUError` whose one-line
message carries the FMU's own log messages, collected by a logger callback
installed at instantiation.

For the master's hot loop, :meth:`FMUInstance.real_reader`,
:meth:`FMUInstance.real_writer` and :meth:`FMUInstance.stepper` return
pre-bound raw ctypes calls (value references resolved once, values read into
and written from numpy buffers in place), so a communication step does no
name lookup and no allocation.

fmpy is imported inside functions only, so importing this module is cheap.
"""

from __future__ import annotations

import ctypes
import functools
import os
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from workbench.errors import FMUError

__all__ = [
    "TerminationRequest",
    "STATUS_TERMINATE",
    "VariableInfo",
    "ModelInfo",
    "FMUInstance",
    "read_model",
    "STATUS_LABELS",
    "KINDS",
]

#: Labels of the FMI status codes 0..5.
STATUS_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")

#: Value kinds the workbench distinguishes (FMI 2 and FMI 3 types map onto these).
KINDS = ("real", "integer", "boolean", "string", "other")

_KIND_OF_TYPE = {
    "Real": "real",
    "Float64": "real",
    "Float32": "real",
    "Integer": "integer",
    "Enumeration": "integer",
    "Int8": "integer",
    "UInt8": "integer",
    "Int16": "integer",
    "UInt16": "integer",
    "Int32": "integer",
    "UInt32": "integer",
    "Int64": "integer",
    "UInt64": "integer",
    "Boolean": "boolean",
    "String": "string",
}

#: FMI 3 integer types by name; FMI 3 enumerations are Int64 values.
_FMI3_INT_TYPES = ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
_FMI3_ACCESS_TYPE = {**{t: t for t in _FMI3_INT_TYPES}, "Enumeration": "Int64", "Integer": "Int32",
                     "Float64": "Float64", "Float32": "Float32", "Real": "Float64"}

#: Pseudo status the FMI 3 stepper returns when the FMU set ``terminateSimulation`` (above every FMI status,
#: so that the master's ``status > 1`` test, its only check on the hot path, catches it).
STATUS_TERMINATE = 16

#: ``fmi2StatusKind`` values of FMI 2.
_FMI2_LAST_SUCCESSFUL_TIME = 2
_FMI2_TERMINATED = 3


class TerminationRequest(Exception):
    """An FMU asked to end the simulation (FMI 2: Discard with ``fmi2Terminated``; FMI 3: ``terminateSimulation``).

    Attributes
    ----------
    instance : FMUInstance
        The FMU that asked.
    time : float
        The time it reached (FMI 2 ``fmi2LastSuccessfulTime``, FMI 3
        ``lastSuccessfulTime``; the end of the step when it does not say).
    step_end : float
        The end of the communication step it was asked to do.
    """

    def __init__(self, instance: "FMUInstance", time: float, step_end: float):
        self.instance, self.time, self.step_end = instance, time, step_end
        super().__init__(f"FMU '{instance.name}' ({instance.model.path.name}) requested termination at t={time:.9g} s")

    @property
    def completed(self) -> bool:
        """True when the FMU reached the end of its communication step before it asked to stop."""
        return abs(self.time - self.step_end) <= 1e-9 * max(1.0, abs(self.step_end))


#: Largest finite Float32 magnitude.
_FLOAT32_MAX = float(np.finfo(np.float32).max)

#: How many log messages each instance keeps (the latest ones).
_MAX_MESSAGES = 50


@dataclass(frozen=True)
class VariableInfo:
    """One variable of a model description.

    Attributes
    ----------
    name : str
        Variable name as in the model description.
    value_reference : int
        FMI value reference.
    causality : str
        ``parameter``, ``calculatedParameter``, ``input``, ``output``, ``local``,
        ``independent`` or ``structuralParameter``.
    variability : str
        ``constant``, ``fixed``, ``tunable``, ``discrete`` or ``continuous``.
    type : str
        FMI type name (``Real``, ``Integer``, ``Float64``, ``Int32``, ...).
    kind : str
        One of :data:`KINDS`.
    unit : str or None
        Unit, from the variable or its declared type.
    start : str or None
        Start value as written in the model description.
    initial : str or None
        ``exact``, ``approx``, ``calculated`` or None.
    description : str or None
    array : bool
        An FMI 3 array variable (it has dimensions): not a scalar signal.
    """

    name: str
    value_reference: int
    causality: str
    variability: str
    type: str
    kind: str
    unit: str | None = None
    start: str | None = None
    initial: str | None = None
    description: str | None = None
    array: bool = False

    @property
    def settable(self) -> bool:
        """True if the master may set this variable before initialisation."""
        if self.variability == "constant":
            return False
        if self.causality in ("parameter", "input", "structuralParameter"):
            return True
        return self.causality == "local" and self.initial in ("exact", "approx")


@dataclass(frozen=True)
class ModelInfo:
    """What the workbench needs to know of an FMU before loading it.

    Attributes
    ----------
    path : Path
        The ``.fmu`` file.
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    model_name, guid, model_identifier : str
        From the model description.
    variables : tuple of VariableInfo
        Every scalar variable, in model-description order.
    can_handle_variable_step : bool
        ``canHandleVariableCommunicationStepSize``.
    """

    path: Path
    fmi_version: str
    model_name: str
    guid: str
    model_identifier: str
    variables: tuple[VariableInfo, ...]
    can_handle_variable_step: bool = True
    _by_name: dict[str, VariableInfo] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._by_name.update({v.name: v for v in self.variables})

    def variable(self, name: str) -> VariableInfo | None:
        """Return the variable called ``name``, or None."""
        return self._by_name.get(name)

    def outputs(self) -> list[VariableInfo]:
        """Return the variables with causality ``output``."""
        return [v for v in self.variables if v.causality == "output"]

    def inputs(self) -> list[VariableInfo]:
        """Return the variables with causality ``input``."""
        return [v for v in self.variables if v.causality == "input"]


def read_model(path: str | os.PathLike) -> ModelInfo:
    """Read an FMU's model description into a :class:`ModelInfo`.

    Parameters
    ----------
    path : path-like
        A ``.fmu`` file (FMI 2.0 or 3.0 with co-simulation).

    Returns
    -------
    ModelInfo

    Raises
    ------
    FMUError
        If the file is missing, is not an FMU, or has no co-simulation interface.
    """
    from fmpy import read_model_description

    path = Path(path)
    if not path.is_file():
        raise FMUError(f"{path}: FMU file not found")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain exceptions on bad archives
        raise FMUError(f"{path}: modelDescription.xml: a readable FMI model description ({_one_line(exc)})") from None
    if md.coSimulation is None:
        raise FMUError(f"{path}: coSimulation: an FMU with a co-simulation interface")
    variables = []
    for v in md.modelVariables:
        unit = v.unit
        if unit is None and v.declaredType is not None:
            unit = getattr(v.declaredType, "unit", None)
        # FMI 3 arrays are not scalar signals: the master neither reads nor connects them
        kind = "other" if getattr(v, "dimensions", None) else _KIND_OF_TYPE.get(v.type, "other")
        variables.append(
            VariableInfo(
                name=v.name,
                value_reference=int(v.valueReference),
                causality=v.causality or "local",
                variability=v.variability or "continuous",
                type=v.type,
                kind=kind,
                unit=unit,
                start=v.start,
                initial=v.initial,
                description=v.description,
                array=bool(getattr(v, "dimensions", None)),
            )
        )
    return ModelInfo(
        path=path.resolve(),
        fmi_version=md.fmiVersion,
        model_name=md.modelName,
        guid=md.guid,
        model_identifier=md.coSimulation.modelIdentifier,
        variables=tuple(variables),
        can_handle_variable_step=bool(getattr(md.coSimulation, "canHandleVariableCommunicationStepSize", True)),
    )


def _one_line(exc: BaseException | str) -> str:
    return " | ".join(line.strip() for line in str(exc).splitlines() if line.strip())


class _LogHub:
    """Collects FMI 2 log messages of every instance, keyed by instance name.

    fmpy's native logger proxy formats the variadic message and calls one
    Python callback; a single callback structure serves every FMI 2 instance.
    """

    def __init__(self) -> None:
        self.queues: dict[str, deque] = {}
        self.categories: dict[str, set[str]] = {}  # log categories each instance used
        self._callbacks = None

    def queue(self, name: str) -> deque:
        q = self.queues.get(name)
        if q is None:
            q = self.queues[name] = deque(maxlen=_MAX_MESSAGES)
        return q

    def fmi2_callbacks(self):
        if self._callbacks is None:
            from fmpy import calloc, free
            from fmpy.fmi2 import (
                fmi2CallbackAllocateMemoryTYPE,
                fmi2CallbackFreeMemoryTYPE,
                fmi2CallbackFunctions,
                fmi2CallbackLoggerTYPE,
            )

            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self._log2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            try:
                from fmpy.logging import addLoggerProxy

                addLoggerProxy(ctypes.byref(cb))
            except Exception:  # pragma: no cover - the proxy ships with fmpy
                pass
            self._callbacks = cb
        return self._callbacks

    def _log2(self, env, instance_name, status, category, message) -> None:
        name = instance_name.decode("utf-8", "replace") if instance_name else "?"
        text = message.decode("utf-8", "replace") if message else ""
        self.queue(name).append((int(status), _one_line(text)))
        self.categories.setdefault(name, set()).add(category.decode("utf-8", "replace") if category else "")


_HUB = _LogHub()


class FMUInstance:
    """One instance of a co-simulation FMU, driven through fmpy's low-level API.

    Parameters
    ----------
    model : ModelInfo
        The FMU's description (from :func:`read_model`).
    instance_name : str
        Unique name of this instance (the scenario's FMU key).
    unzip_dir : path-like, optional
        Where the FMU is (or is to be) extracted; a temporary folder when None.
        A folder that already holds the extracted FMU is used as it is.
    """

    def __init__(self, model: ModelInfo, instance_name: str, unzip_dir: str | os.PathLike | None = None):
        self.model = model
        self.name = instance_name
        self._unzip_dir = unzip_dir
        self._fmu = None
        self._fmi3 = model.fmi_version.startswith("3")
        self._handle = None
        self._state = "new"
        self.messages: deque = _HUB.queue(instance_name) if not self._fmi3 else deque(maxlen=_MAX_MESSAGES)
        self.messages.clear()
        #: the log categories the FMU used so far (FMI 2 and 3)
        self.log_categories: set[str] = _HUB.categories.setdefault(instance_name, set()) if not self._fmi3 else set()
        self.log_categories.clear()
        self._names = {v.value_reference: v.name for v in model.variables}
        # FMI 3 has one get/set function per type: the access type of each value reference
        self._access = {v.value_reference: _FMI3_ACCESS_TYPE.get(v.type, v.type) for v in model.variables}

    # -- life cycle ---------------------------------------------------------------

    def load(self) -> None:
        """Extract the FMU and load its shared library."""
        from fmpy import extract

        try:
            given = None if self._unzip_dir is None else Path(self._unzip_dir)
            if given is not None and (given / "modelDescription.xml").is_file():
                unzip = str(given)  # already extracted (shared by instances of one FMU)
            else:
                unzip = extract(str(self.model.path), unzipdir=None if given is None else str(given))
                if given is None:
                    self._owned_unzip = unzip  # a temporary folder of this instance: removed by free()
            kwargs = dict(
                guid=self.model.guid,
                unzipDirectory=unzip,
                modelIdentifier=self.model.model_identifier,
                instanceName=self.name,
            )
            if self._fmi3:
                from fmpy.fmi3 import FMU3Slave

                self._fmu = FMU3Slave(**kwargs)
            else:
                from fmpy.fmi2 import FMU2Slave

                self._fmu = FMU2Slave(**kwargs)
        except Exception as exc:
            raise FMUError(f"{self.model.path}: binaries: a shared library this platform can load ({_one_line(exc)})") from None
        self._unzip = unzip
        self._state = "loaded"

    def instantiate(self, logging_on: bool = True) -> None:
        """Instantiate the FMU with a logger that collects its messages."""
        try:
            if self._fmi3:
                self._fmu.instantiate(loggingOn=logging_on, logMessage=self._log3)
            else:
                self._fmu.instantiate(callbacks=_HUB.fmi2_callbacks(), loggingOn=logging_on)
        except Exception as exc:
            raise self._error("instantiate", exc) from None
        self._handle = self._fmu.component
        self._state = "instantiated"

    def _log3(self, env, status, category, message) -> None:
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        self.messages.append((int(status), _one_line(text)))
        self.log_categories.add(category.decode("utf-8", "replace") if isinstance(category, bytes) else str(category or ""))

    def setup_experiment(self, start_time: float, stop_time: float | None = None) -> None:
        """Set start and stop time (FMI 3 takes them at enter-initialisation)."""
        self._start, self._stop = float(start_time), stop_time
        if not self._fmi3:
            self._call("setupExperiment", self._fmu.setupExperiment, startTime=self._start, stopTime=stop_time)

    def enter_initialization_mode(self) -> None:
        """Enter initialisation mode."""
        if self._fmi3:
            start = getattr(self, "_start", 0.0)
            self._call("enterInitializationMode", self._fmu.enterInitializationMode,
                       startTime=start, stopTime=getattr(self, "_stop", None))
        else:
            self._call("enterInitializationMode", self._fmu.enterInitializationMode)

    def exit_initialization_mode(self) -> None:
        """Exit initialisation mode; the instance is ready to step."""
        self._call("exitInitializationMode", self._fmu.exitInitializationMode)
        self._state = "stepping"

    def do_step(self, current_time: float, step_size: float) -> None:
        """One communication step (convenience path; the master uses :meth:`stepper`)."""
        self._call(f"doStep at t={current_time:g}", self._fmu.doStep, current_time, step_size)

    def terminate(self) -> None:
        """Terminate the simulation (skipped after a fatal error)."""
        if self._state in ("instantiated", "stepping"):  # not after error or fatal
            self._call("terminate", self._fmu.terminate)
            self._state = "terminated"

    def free(self) -> None:
        """Free the instance, unload its library and remove its own extraction folder; never raises."""
        if self._fmu is None:
            owned = getattr(self, "_owned_unzip", None)
            if owned:
                import shutil

                shutil.rmtree(owned, ignore_errors=True)
                self._owned_unzip = None
            return
        try:
            if self._state != "fatal" and self._handle is not None:
                self._fmu.freeInstance()
            else:
                self._fmu.freeLibrary()
        except Exception:
            pass
        self._fmu = None
        self._handle = None
        self._state = "freed"
        owned = getattr(self, "_owned_unzip", None)
        if owned:
            import shutil

            shutil.rmtree(owned, ignore_errors=True)
            self._owned_unzip = None

    # -- values -------------------------------------------------------------------

    def get_real(self, vrs: Sequence[int]) -> list[float]:
        """Return real values of the value references ``vrs`` (FMI 3: Float64 or Float32)."""
        if self._fmi3:
            return self._get3("getReal", vrs, "Float64", float)
        return self._call("getReal", self._fmu.getReal, list(vrs))

    def set_real(self, vrs: Sequence[int], values: Sequence[float]) -> None:
        """Set real values (FMI 3: Float64 or Float32)."""
        if self._fmi3:
            return self._set3("setReal", vrs, [float(v) for v in values], "Float64")
        self._call("setReal", self._fmu.setReal, list(vrs), [float(v) for v in values])

    def get_integer(self, vrs: Sequence[int]) -> list[int]:
        """Return integer values (FMI 3: each with its own type, Int8 .. UInt64, enumerations Int64)."""
        if self._fmi3:
            return self._get3("getInteger", vrs, "Int32", int)
        return self._call("getInteger", self._fmu.getInteger, list(vrs))

    def set_integer(self, vrs: Sequence[int], values: Sequence[int]) -> None:
        """Set integer values (FMI 3: each with its own type)."""
        if self._fmi3:
            return self._set3("setInteger", vrs, [int(v) for v in values], "Int32")
        self._call("setInteger", self._fmu.setInteger, list(vrs), [int(v) for v in values])

    def _groups3(self, vrs: Sequence[int], default: str) -> dict[str, list[int]]:
        """Positions in ``vrs`` grouped by FMI 3 access type (``Float64``, ``UInt64``, ...)."""
        groups: dict[str, list[int]] = {}
        for i, vr in enumerate(vrs):
            groups.setdefault(self._access.get(vr, default), []).append(i)
        return groups

    def _get3(self, what: str, vrs: Sequence[int], default: str, cast: Callable) -> list:
        vrs = list(vrs)
        out: list = [None] * len(vrs)
        for typ, pos in self._groups3(vrs, default).items():
            values = self._call(what, getattr(self._fmu, f"get{typ}"), [vrs[i] for i in pos])
            for i, v in zip(pos, values):
                out[i] = cast(v)
        return out

    def _set3(self, what: str, vrs: Sequence[int], values: Sequence, default: str) -> None:
        vrs = list(vrs)
        for typ, pos in self._groups3(vrs, default).items():
            self._call(what, getattr(self._fmu, f"set{typ}"), [vrs[i] for i in pos], [values[i] for i in pos])

    def get_boolean(self, vrs: Sequence[int]) -> list[bool]:
        """Return boolean values."""
        return [bool(v) for v in self._call("getBoolean", self._fmu.getBoolean, list(vrs))]

    def set_boolean(self, vrs: Sequence[int], values: Sequence[bool]) -> None:
        """Set boolean values."""
        self._call("setBoolean", self._fmu.setBoolean, list(vrs), [bool(v) for v in values])

    def get_string(self, vrs: Sequence[int]) -> list[str]:
        """Return string values."""
        values = self._call("getString", self._fmu.getString, list(vrs))
        return [v.decode("utf-8") if isinstance(v, bytes) else v for v in values]

    def set_string(self, vrs: Sequence[int], values: Sequence[str]) -> None:
        """Set string values."""
        self._call("setString", self._fmu.setString, list(vrs), [str(v) for v in values])

    def get(self, var: VariableInfo) -> Any:
        """Return one variable's value, whatever its kind."""
        getter = {"real": self.get_real, "integer": self.get_integer,
                  "boolean": self.get_boolean, "string": self.get_string}[var.kind]
        return getter([var.value_reference])[0]

    def set(self, var: VariableInfo, value: Any) -> None:
        """Set one variable's value, whatever its kind."""
        setter = {"real": self.set_real, "integer": self.set_integer,
                  "boolean": self.set_boolean, "string": self.set_string}[var.kind]
        setter([var.value_reference], [value])

    # -- pre-bound raw calls for the hot loop -------------------------------------

    def real_reader(self, vrs: Sequence[int], out: np.ndarray) -> Callable[[], int]:
        """Return a no-argument call that reads ``vrs`` into ``out`` in place.

        Parameters
        ----------
        vrs : sequence of int
            Value references of real variables.
        out : numpy.ndarray
            Contiguous float64 buffer (or view) of ``len(vrs)`` elements; it
            must outlive the returned callable.

        Returns
        -------
        callable
            Calling it performs the FMI get and returns the FMI status code.
        """
        name = "fmi3GetFloat64" if self._fmi3 else "fmi2GetReal"
        return self._bind(name, vrs, out)

    def real_writer(self, vrs: Sequence[int], values: np.ndarray) -> Callable[[], int]:
        """Return a no-argument call that sets ``vrs`` from ``values`` (see :meth:`real_reader`)."""
        name = "fmi3SetFloat64" if self._fmi3 else "fmi2SetReal"
        return self._bind(name, vrs, values)

    def _bind(self, fname: str, vrs: Sequence[int], buf: np.ndarray) -> Callable[[], int]:
        if buf.dtype != np.float64 or not buf.flags["C_CONTIGUOUS"] or buf.size != len(vrs):
            raise ValueError("buffer must be a contiguous float64 array matching the value references")
        if self._fmi3 and any(self._access.get(vr) == "Float32" for vr in vrs):
            return self._bind_mixed3(fname, list(vrs), buf)
        n = len(vrs)
        vr_arr = (ctypes.c_uint32 * n)(*vrs)
        ptr = buf.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        # The same symbol as fmpy's bound function, as a second function object
        # without argtypes, called with ready ctypes arguments: ctypes then
        # passes them as they are, instead of converting the two pointers
        # through argtypes on every call (about a fifth of such a call's cost).
        raw = self._fmu.dll[self._fmu._functions[fname].__name__]
        raw.restype = ctypes.c_int
        size = ctypes.c_size_t(n)
        args = (ctypes.c_void_p(self._handle), vr_arr, size, ptr) + ((size,) if self._fmi3 else ())
        call = functools.partial(raw, *args)
        call._keep = (vr_arr, buf)  # keep the ctypes array and the numpy buffer alive
        return call

    def _bind_mixed3(self, fname: str, vrs: list[int], buf: np.ndarray) -> Callable[[], int]:
        """FMI 3 reader/writer over Float64 and Float32 variables: one raw call per type."""
        read = "Get" in fname
        pos64 = [i for i, vr in enumerate(vrs) if self._access.get(vr) != "Float32"]
        pos32 = np.array([i for i, vr in enumerate(vrs) if self._access.get(vr) == "Float32"], dtype=np.intp)
        n32 = len(pos32)
        vr32 = (ctypes.c_uint32 * n32)(*[vrs[i] for i in pos32])
        b32 = (ctypes.c_float * n32)()
        a32 = np.ctypeslib.as_array(b32)
        f32 = functools.partial(self._fmu._functions["fmi3GetFloat32" if read else "fmi3SetFloat32"],
                                self._handle, vr32, n32, b32, n32)
        b64 = np.zeros(len(pos64))
        idx64 = np.array(pos64, dtype=np.intp)
        f64 = self._bind(fname, [vrs[i] for i in pos64], b64) if pos64 else None

        if read:
            def call() -> int:
                st = f64() if f64 is not None else 0
                st = max(st, f32())
                buf[idx64] = b64
                buf[pos32] = a32
                return st
        else:
            names32 = [self._names.get(vrs[i], str(vrs[i])) for i in pos32]
            mag = np.zeros(n32)
            messages = self.messages

            def call() -> int:
                np.take(buf, idx64, out=b64)
                src = buf[pos32]
                np.abs(src, out=mag)
                if mag.max(initial=0.0) > _FLOAT32_MAX:  # would become infinite: refuse, do not round to inf
                    j = int(np.argmax(mag))
                    messages.append((3, f"value {float(src[j])!r} for Float32 input '{names32[j]}' is outside "
                                        f"the Float32 range (magnitude at most {_FLOAT32_MAX:.8g})"))
                    return 3
                a32[:] = src
                st = f64() if f64 is not None else 0
                return max(st, f32())

        call._keep = (vr32, b32, a32, b64, f64, buf)
        return call

    def stepper(self) -> Callable[[float, float, int], int]:
        """Return ``step(t, h, 1) -> status``: a raw doStep call without Python checks.

        The third argument is ``noSetFMUStatePriorToCurrentPoint`` (always 1 for
        the workbench's master).
        """
        if self._fmi3:
            f = self._fmu._functions["fmi3DoStep"]
            outs = [ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()]
            refs = [ctypes.byref(o) for o in outs]
            handle = self._handle

            terminate = outs[1]
            self._last3 = outs[3]

            def step3(t: float, h: float, flag: int = 1, _f=f, _h=handle, _r=refs) -> int:
                st = _f(_h, t, h, bool(flag), *_r)
                if terminate.value and st <= 1:
                    return STATUS_TERMINATE  # the FMU asks to end the simulation (see check_step)
                return st

            step3._keep = outs
            return step3
        f = self._fmu._functions["fmi2DoStep"]
        return functools.partial(f, self._handle)

    # -- errors -------------------------------------------------------------------

    def check(self, status: int, what: str) -> None:
        """Raise :class:`FMUError` if ``status`` (from a raw call) is discard or worse."""
        if status > 1:
            raise self._status_error(what, status)

    def check_step(self, status: int, t: float, h: float) -> None:
        """Check a raw doStep's status: :class:`TerminationRequest` for a request to stop, else as :meth:`check`.

        FMI 2: a Discard is a request to stop when ``fmi2GetBooleanStatus(fmi2Terminated)``
        is true and the FMU logged no error (then ``fmi2LastSuccessfulTime`` is the
        time reached). FMI 3: the
        stepper's :data:`STATUS_TERMINATE`. Any other Discard fails the run.
        """
        if status <= 1:
            return
        if status == STATUS_TERMINATE:
            last = float(self._last3.value) if getattr(self, "_last3", None) is not None else t + h
            raise TerminationRequest(self, last if last > t else t + h, t + h)
        if status == 2 and not self._fmi3:
            try:
                terminated = bool(self._fmu.getBooleanStatus(_FMI2_TERMINATED))
            except Exception:  # an FMU that cannot say has not asked
                terminated = False
            # pythonfmu reports fmi2Terminated after every discarded step; a discard that the FMU
            # explained with an error message is a failure, not a request to stop
            if terminated and not any(level >= 3 for level, _ in self.messages):
                try:
                    last = float(self._fmu.getRealStatus(_FMI2_LAST_SUCCESSFUL_TIME))
                except Exception:
                    last = t + h
                raise TerminationRequest(self, last, t + h)
        self.check(status, f"doStep at t={t:.9g}")

    def _call(self, what: str, fn: Callable, *args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            raise self._error(what, exc) from None

    def _error(self, what: str, exc: Exception) -> FMUError:
        status = getattr(exc, "status", None)
        if status is not None:
            return self._status_error(what, int(status))
        if self._state in ("loaded",) and what == "instantiate":
            self._state = "fatal"
        return FMUError(self._describe(what, _one_line(exc)))

    def _status_error(self, what: str, status: int) -> FMUError:
        label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else f"status {status}"
        if status >= 3:
            self._state = "fatal" if status == 4 else "error"
        return FMUError(self._describe(what, f"returned {label}"))

    def _describe(self, what: str, problem: str) -> str:
        msgs = [m for s, m in self.messages if s >= 1] or [m for _, m in self.messages]
        text = f"FMU '{self.name}' ({self.model.path.name}): {what}: {problem}"
        if msgs:
            text += ": " + "; ".join(msgs[-5:])
        return text

    def __repr__(self) -> str:
        return f"FMUInstance({self.name!r}, {self.model.path.name!r}, state={self._state!r})"
