"""The raw fast path of an FMU instance: pre-bound ctypes calls for the master's hot loop.

:meth:`RawCalls.real_reader` and :meth:`RawCalls.real_writer` return
no-argument calls that read real variables into a numpy buffer, or write them
from one, in place (value references resolved once); :meth:`RawCalls.stepper`
returns a doStep call without Python checks; :meth:`RawCalls3.array_reader` and
:meth:`RawCalls3.array_writer` do the same for FMI 3 Float64 arrays (one call for
all of an FMU's arrays, ``nValues`` their total size). Each returns the FMI status
code; the caller checks it (:meth:`workbench.fmi.instance.FMUInstance.check`).

This is the one module that uses fmpy's internals, and it uses them because
fmpy's public calls convert their arguments on every call:

* ``slave._functions[name]``: fmpy's ctypes function objects, with argtypes,
  for the calls whose arguments are plain numbers (doStep);
* ``slave.dll[symbol]``: the same symbol as a second ctypes function object
  without argtypes, called with ready ctypes arguments, so that ctypes passes
  them as they are instead of converting the two pointers through argtypes
  on every call (about a fifth of such a call's cost).

When fmpy changes these members, this module is the one to adapt.
"""

from __future__ import annotations

import ctypes
import functools
from abc import ABC, abstractmethod
from collections import deque
from typing import Callable, Mapping, Sequence

import numpy as np

from workbench.fmi.status import FMIStatus

__all__ = ["STATUS_TERMINATE", "RawCalls", "RawCalls2", "RawCalls3"]

#: Pseudo status the FMI 3 stepper returns when the FMU set ``terminateSimulation`` (above every FMI status,
#: so that the master's ``status > WARNING`` test, its only check on the hot path, catches it).
STATUS_TERMINATE = int(FMIStatus.TERMINATE)

#: Largest finite Float32 magnitude.
_FLOAT32_MAX = float(np.finfo(np.float32).max)


def _check_buffer(vrs: Sequence[int], buf: np.ndarray) -> None:
    if buf.dtype != np.float64 or not buf.flags["C_CONTIGUOUS"] or buf.size != len(vrs):
        raise ValueError("buffer must be a contiguous float64 array matching the value references")


class RawCalls(ABC):
    """Pre-bound raw calls of one instantiated FMU (see the module docstring).

    Parameters
    ----------
    slave : fmpy.fmi2.FMU2Slave or fmpy.fmi3.FMU3Slave
        The loaded, instantiated fmpy slave.
    """

    #: Names of the real get and set functions.
    GET_REAL = SET_REAL = ""

    def __init__(self, slave):
        self.slave = slave
        self.handle = slave.component

    def raw_symbol(self, fname: str):
        """The C function of fmpy's function ``fname`` as a ctypes object without argtypes, returning int."""
        raw = self.slave.dll[self.slave._functions[fname].__name__]
        raw.restype = ctypes.c_int
        return raw

    def bind(self, fname: str, vrs: Sequence[int], buf: np.ndarray) -> Callable[[], int]:
        """``fname(handle, vrs, n, buf[, n])`` with every argument ready: a call of no arguments."""
        _check_buffer(vrs, buf)
        n = len(vrs)
        vr_arr = (ctypes.c_uint32 * n)(*vrs)
        ptr = buf.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        size = ctypes.c_size_t(n)
        call = functools.partial(self.raw_symbol(fname), ctypes.c_void_p(self.handle), vr_arr, size, ptr,
                                 *self.trailing(size))
        call.keep = (vr_arr, buf)  # keep the ctypes array and the numpy buffer alive
        return call

    def trailing(self, size: ctypes.c_size_t) -> tuple:
        """Arguments after the value pointer (FMI 3 passes the number of values again)."""
        return ()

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
        return self.bind(self.GET_REAL, vrs, out)

    def real_writer(self, vrs: Sequence[int], values: np.ndarray) -> Callable[[], int]:
        """Return a no-argument call that sets ``vrs`` from ``values`` (see :meth:`real_reader`)."""
        return self.bind(self.SET_REAL, vrs, values)

    @abstractmethod
    def stepper(self) -> Callable[[float, float, int], int]:
        """Return ``step(t, h, 1) -> status``: a raw doStep call without Python checks.

        The third argument is ``noSetFMUStatePriorToCurrentPoint`` (always 1 for
        the workbench's master).
        """


class RawCalls2(RawCalls):
    """The fast path of an FMI 2 instance."""

    GET_REAL, SET_REAL = "fmi2GetReal", "fmi2SetReal"

    def stepper(self) -> Callable[[float, float, int], int]:
        """Return ``step(t, h, 1) -> status`` (``fmi2DoStep``)."""
        return functools.partial(self.slave._functions["fmi2DoStep"], self.handle)


class RawCalls3(RawCalls):
    """The fast path of an FMI 3 instance: Float64 and Float32 variables, and ``terminateSimulation``.

    Parameters
    ----------
    slave : fmpy.fmi3.FMU3Slave
    access : mapping of int to str
        The access type (``Float64``, ``Float32``, ...) of each value reference.
    names : mapping of int to str
        The variable name of each value reference (for messages).
    messages : deque
        The instance's log messages: a Float32 writer files its refusals there.
    """

    GET_REAL, SET_REAL = "fmi3GetFloat64", "fmi3SetFloat64"

    def __init__(self, slave, access: Mapping[int, str], names: Mapping[int, str], messages: deque):
        super().__init__(slave)
        self.access, self.names, self.messages = access, names, messages
        self.last_time = ctypes.c_double()  # lastSuccessfulTime of the latest doStep

    def trailing(self, size: ctypes.c_size_t) -> tuple:
        return (size,)

    def bind(self, fname: str, vrs: Sequence[int], buf: np.ndarray) -> Callable[[], int]:
        if any(self.access.get(vr) == "Float32" for vr in vrs):
            _check_buffer(vrs, buf)
            return self.bind_mixed(fname, list(vrs), buf)
        return super().bind(fname, vrs, buf)

    def bind_mixed(self, fname: str, vrs: list[int], buf: np.ndarray) -> Callable[[], int]:
        """A reader/writer over Float64 and Float32 variables: one raw call per type."""
        read = "Get" in fname
        pos64 = [i for i, vr in enumerate(vrs) if self.access.get(vr) != "Float32"]
        pos32 = np.array([i for i, vr in enumerate(vrs) if self.access.get(vr) == "Float32"], dtype=np.intp)
        n32 = len(pos32)
        vr32 = (ctypes.c_uint32 * n32)(*[vrs[i] for i in pos32])
        b32 = (ctypes.c_float * n32)()
        a32 = np.ctypeslib.as_array(b32)
        f32 = functools.partial(self.slave._functions["fmi3GetFloat32" if read else "fmi3SetFloat32"],
                                self.handle, vr32, n32, b32, n32)
        b64 = np.zeros(len(pos64))
        idx64 = np.array(pos64, dtype=np.intp)
        f64 = super().bind(fname, [vrs[i] for i in pos64], b64) if pos64 else None

        if read:
            def call() -> int:
                st = f64() if f64 is not None else 0
                st = max(st, f32())
                buf[idx64] = b64
                buf[pos32] = a32
                return st
        else:
            names32 = [self.names.get(vrs[i], str(vrs[i])) for i in pos32]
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

        call.keep = (vr32, b32, a32, b64, f64, buf)
        return call

    def array_call(self, fname: str, vrs: Sequence[int], buf: np.ndarray) -> Callable[[], int]:
        """``fname(handle, vrs, len(vrs), buf, buf.size)``: Float64 arrays (and scalars) whose values, one
        variable after the other in row major order, fill all of ``buf`` (FMI 3's ``nValues``)."""
        if buf.dtype != np.float64 or not buf.flags["C_CONTIGUOUS"]:
            raise ValueError("buffer must be a contiguous float64 array")
        n = len(vrs)
        vr_arr = (ctypes.c_uint32 * n)(*vrs)
        ptr = buf.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        call = functools.partial(self.raw_symbol(fname), ctypes.c_void_p(self.handle), vr_arr, ctypes.c_size_t(n),
                                 ptr, ctypes.c_size_t(buf.size))
        call.keep = (vr_arr, buf)  # keep the ctypes array and the numpy buffer alive
        return call

    def array_reader(self, vrs: Sequence[int], out: np.ndarray) -> Callable[[], int]:
        """A no-argument call that reads the Float64 arrays ``vrs`` into ``out`` (their total size) in place."""
        return self.array_call(self.GET_REAL, vrs, out)

    def array_writer(self, vrs: Sequence[int], values: np.ndarray) -> Callable[[], int]:
        """A no-argument call that sets the Float64 arrays ``vrs`` from ``values`` (their total size)."""
        return self.array_call(self.SET_REAL, vrs, values)

    def stepper(self) -> Callable[[float, float, int], int]:
        """Return ``step(t, h, 1) -> status`` (``fmi3DoStep``); :data:`STATUS_TERMINATE` when the FMU asks to stop.

        The FMU's ``lastSuccessfulTime`` of the latest call is in :attr:`last_time`.
        """
        f = self.slave._functions["fmi3DoStep"]
        flags = [ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()]
        terminate = flags[1]
        refs = [ctypes.byref(o) for o in flags] + [ctypes.byref(self.last_time)]

        def step3(t: float, h: float, flag: int = 1, _f=f, _h=self.handle, _r=refs) -> int:
            st = _f(_h, t, h, bool(flag), *_r)
            if terminate.value and st <= 1:
                return STATUS_TERMINATE  # the FMU asks to end the simulation (see FMUInstance.check_step)
            return st

        step3.keep = (flags, self.last_time)
        return step3
