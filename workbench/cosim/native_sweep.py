"""The master's step loop in C, for runs whose every FMU is an FMI 2 FMU on the raw real-signal path.

The Python step functions of :mod:`workbench.cosim.steps` cost the master
about 50 k instructions per communication step of the paper's loop (three
FMUs: a Python function, nine ctypes calls, a numpy gather; 9 % of the step,
``bench/instructions.py``). ``native_sweep.c`` does the same work in C for a
range of steps at a time: per FMU and step the same calls in the same order
(Gauss-Seidel or Jacobi), the inputs gathered and scaled from the signal
vector with the same two roundings (``y * gain``, then ``+ offset``; compiled
without contraction into fused multiply-adds), the outputs read into the
same slices of ``y``, the recorded rows copied on the same grid and the
doStep wall time added up. It returns at the first call whose status is
above fmi2Warning, naming the FMU and the call; the master raises from there
through the instance's own checks, so errors, termination requests and the
completion of an interrupted step are those of the Python loop. The results
are the same floats (the whole test suite runs on it; ``tests/test_native_sweep.py``
compares both loops).

A run uses it when every FMU is FMI 2 and its plan holds the raw calls of
:class:`~workbench.fmi.raw.RawCalls2` (no integer or boolean signals, no
FMI 3 arrays, no timing wrapper of the profile; an isolated run's watch
wrappers are taken apart, and the C loop writes the watch block before each
call as they do, so that a hung call is named the same way), a C
compiler is there (``$CC``, else ``cc``; the library is compiled once into
the native kernels' cache, :func:`workbench.robot.kernels.compiled_library`) and ``WORKBENCH_MASTER_LOOP`` is not ``python``.
Otherwise the Python loop runs, with the same results.

Steps run in chunks of at most :data:`CHUNK` between returns to Python, so
that a signal (Ctrl-C, SIGTERM) is acted on within that many steps and the
step observers are called on their own step counts.
"""

from __future__ import annotations

import ctypes
import functools
import os
import threading
from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["CHUNK", "LOOP_VARIABLE", "NativeSweep", "native_sweep", "sweep_library"]

#: Most communication steps between two returns to Python.
CHUNK = 64
#: Environment variable: ``python`` runs the Python step loop even where the C one could run.
LOOP_VARIABLE = "WORKBENCH_MASTER_LOOP"
#: The calls a failure may be in, by the C code's number.
CALLS = ("setReal", "doStep", "getReal")

_SOURCE = Path(__file__).with_name("native_sweep.c")
_LOCK = threading.Lock()
_LIBRARY: list = []  # [ctypes function or None], once per process


class _FMU(ctypes.Structure):
    _fields_ = [
        ("component", ctypes.c_void_p),
        ("do_step", ctypes.c_void_p),
        ("set_real", ctypes.c_void_p),
        ("in_vr", ctypes.c_void_p),
        ("n_in", ctypes.c_size_t),
        ("in_index", ctypes.c_void_p),
        ("gain", ctypes.c_void_p),
        ("offset", ctypes.c_void_p),
        ("u", ctypes.c_void_p),
        ("get_real", ctypes.c_void_p),
        ("out_vr", ctypes.c_void_p),
        ("n_out", ctypes.c_size_t),
        ("out", ctypes.c_void_p),
    ]


class _Progress(ctypes.Structure):
    _fields_ = [("done", ctypes.c_long), ("filled", ctypes.c_long), ("step_time", ctypes.c_double),
                ("fmu", ctypes.c_int), ("call", ctypes.c_int), ("status", ctypes.c_int)]


def sweep_library():
    """The compiled ``wb_sweep_steps`` as a ctypes function, or None (no compiler, or it failed); cached."""
    with _LOCK:
        if _LIBRARY:
            return _LIBRARY[0]
        from workbench.robot.kernels import compiled_library

        fn = None
        try:
            path = compiled_library(_SOURCE.read_text(), "native_sweep")
            if path is not None:
                fn = ctypes.CDLL(str(path)).wb_sweep_steps
                fn.restype = ctypes.c_int
                fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                               ctypes.c_long, ctypes.c_long, ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p,
                               ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(_Progress)]
        except OSError:  # the source missing from an install, or a library that does not load
            fn = None
        _LIBRARY.append(fn)
        return fn


def _address(fn) -> int | None:
    """The C address of a ctypes function object."""
    try:
        return ctypes.cast(fn, ctypes.c_void_p).value
    except (TypeError, ctypes.ArgumentError):
        return None


def _unwatched(call, watch: list):
    """The raw call inside an isolated child's watch wrapper (its block and codes appended to ``watch``); else ``call``."""
    watched = getattr(call, "watched", None)
    if watched is None:
        return call
    raw, block, codes = watched
    watch.append((block, codes))
    return raw


def _raw_bound(call) -> tuple[int, int, ctypes.Array, int, int] | None:
    """(function, component, value references, count, buffer address) of a raw bound get or set, else None."""
    if not isinstance(call, functools.partial) or getattr(call, "keep", None) is None or len(call.args) != 4:
        return None
    handle, vr_arr, size, ptr = call.args
    fn = _address(call.func)
    if fn is None or not isinstance(handle, ctypes.c_void_p) or not isinstance(size, ctypes.c_size_t):
        return None
    return fn, handle.value or 0, vr_arr, size.value, ctypes.cast(ptr, ctypes.c_void_p).value or 0


class NativeSweep:
    """The C step loop set up for one run's plans (see the module); make it with :func:`native_sweep`.

    Attributes
    ----------
    progress
        The C loop's counters: ``done`` (steps completed), ``filled`` (rows recorded), ``step_time``
        (doStep wall time of the last call, s) and, after a failure, ``fmu``, ``call`` and ``status``.
    """

    def __init__(self, fn, algorithm: int, fmus, keep: list, y: np.ndarray, watch: tuple[int, int] | None = None):
        self._fn, self._algorithm, self._fmus, self._keep, self._y = fn, algorithm, fmus, keep, y
        self._watch: int | None = watch[0] if watch is not None else None
        self._codes: int | None = watch[1] if watch is not None else None
        self.progress = _Progress()
        self._progress_ref = ctypes.byref(self.progress)

    def run(self, first: int, last: int, start: float, h: float, rows: np.ndarray, every: int, filled: int) -> bool:
        """Steps ``first .. last - 1``; True when they all completed, False at a failing call (see ``progress``)."""
        p = self.progress
        p.done, p.filled, p.step_time = first, filled, 0.0
        failed = self._fn(self._algorithm, len(self._fmus), self._fmus, start, h, first, last,
                          self._y.ctypes.data, self._y.size, rows.ctypes.data, every, self._watch, self._codes,
                          self._progress_ref)
        return not failed


def native_sweep(plans: Sequence, y: np.ndarray, rows: np.ndarray, algorithm: str) -> NativeSweep | None:
    """The C step loop for these plans, or None where the Python loop must run (see the module).

    Parameters
    ----------
    plans : sequence of workbench.cosim.plan.FMUPlan
        Bound (:meth:`~workbench.cosim.plan.SignalPlan.bind`), in sweep order.
    y : numpy.ndarray
        The signal vector.
    rows : numpy.ndarray
        The recorder's rows, ``(points, y.size)``.
    algorithm : str
        ``"gauss-seidel"`` or ``"jacobi"``.
    """
    from workbench.fmi.raw import RawCalls2

    if os.environ.get(LOOP_VARIABLE, "").strip().lower() == "python" or algorithm not in ("gauss-seidel", "jacobi"):
        return None
    if not (y.dtype == np.float64 and y.flags["C_CONTIGUOUS"] and rows.dtype == np.float64
            and rows.flags["C_CONTIGUOUS"] and rows.ndim == 2 and rows.shape[1] == y.size):
        return None
    fmus = (_FMU * len(plans))()
    keep: list = [fmus]
    base = y.ctypes.data
    watch: list = []
    for k, p in enumerate(plans):
        if p.slow_in or p.slow_out or not isinstance(p.instance.raw, RawCalls2):
            return None
        step = _unwatched(p.step, watch)
        if not isinstance(step, functools.partial) or len(step.args) != 1:
            return None
        f = fmus[k]
        f.do_step, f.component = _address(step.func), step.args[0] or 0
        if f.do_step is None:
            return None
        if p.write is not None:
            raw = _raw_bound(_unwatched(p.write, watch))
            g = p.gather
            if raw is None or g is None or raw[1] != f.component or raw[3] != g.idx.size:
                return None
            index = np.ascontiguousarray(g.idx, dtype=np.int64)
            u = np.zeros(g.idx.size)
            keep += [raw[2], index, u]
            f.set_real, f.in_vr, f.n_in = raw[0], ctypes.cast(raw[2], ctypes.c_void_p).value, raw[3]
            f.in_index, f.u = index.ctypes.data, u.ctypes.data
            if g.scaled:
                gain, offset = np.ascontiguousarray(g.gain, float), np.ascontiguousarray(g.offset, float)
                keep += [gain, offset]
                f.gain, f.offset = gain.ctypes.data, offset.ctypes.data
        elif p.put is not None:
            return None
        if p.read is not None:
            raw = _raw_bound(_unwatched(p.read, watch))
            # the outputs' buffer must be the plan's slice of y (the bound reader writes there)
            if raw is None or raw[1] != f.component or not base <= raw[4] < base + y.nbytes:
                return None
            keep.append(raw[2])
            f.get_real, f.out_vr, f.n_out, f.out = raw[0], ctypes.cast(raw[2], ctypes.c_void_p).value, raw[3], raw[4]
        elif p.get is not None:
            return None
    marks: tuple[int, int] | None = None
    if watch:  # an isolated child: every call watched, through one block
        calls = sum(1 + (p.write is not None) + (p.read is not None) for p in plans)
        if len(watch) != calls or len({id(b) for b, _ in watch}) != 1 or len({c for _, c in watch}) != 1:
            return None
        mem, codes = watch[0]
        try:
            block = (ctypes.c_double * len(mem)).from_buffer(mem)
        except (TypeError, ValueError):
            return None
        code_arr = (ctypes.c_double * 3)(*codes)
        keep += [block, code_arr]
        marks = (ctypes.addressof(block), ctypes.addressof(code_arr))
    fn = sweep_library()
    if fn is None:
        return None
    return NativeSweep(fn, 0 if algorithm == "gauss-seidel" else 1, fmus, keep, y, marks)
