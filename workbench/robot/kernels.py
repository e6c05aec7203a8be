"""Generated straight-line programs compiled to machine code and called through ctypes.

The single-sample hot paths of a control step (the model's forces, one
Newton step of forward kinematics, the rod-angle Jacobian) are generated
code (:mod:`workbench.robot.codegen`). As Python each operation is an
interpreted statement; the same program as C, compiled once with the
system's C compiler and called through :mod:`ctypes`, costs little more
than the ctypes call (``bench/controller.py`` measures both).

* :func:`native_kernel` compiles a :class:`~workbench.robot.codegen.Program`
  into a shared library in a cache directory (keyed by a hash of the C
  source and the compiler flags, written atomically so that parallel workers
  can share it) and returns a :class:`NativeKernel`, or ``None`` when native
  kernels are not switched on or no C compiler is available: callers then
  keep the Python function.
* :meth:`NativeKernel.caller` returns a function with the signature of the
  compiled Python one (``f(*inputs) -> tuple``), with its own input and
  output buffers (one per caller: not shared between threads).

The results are bit-for-bit those of the Python function: the C code does
the same IEEE double operations in the same order (``-ffp-contract=off``, no
fast-math), and ``sin``, ``cos``, ``sqrt`` come from the same C math
library Python's :mod:`math` uses. The tests check this on random samples.

Native kernels are an explicit choice, never a side effect of a compiler
on the PATH: they are off unless ``WORKBENCH_NATIVE=1`` (``true``, ``yes``,
``on``) is set in the environment or :func:`set_native` switched them on in
the process (``set_native(False)`` switches them off whatever the
environment says). The ``workbench`` command line switches them on for its
commands (``workbench --native-kernels off ...`` does not); a Python program that
imports the workbench, and the portable controller FMU (which switches its
bundled copy off), run no compiler and write no kernel files.

The cache directory is ``$WORKBENCH_CACHE/kernels``, else
``$XDG_CACHE_HOME/workbench-3prs/kernels`` (``~/.cache`` by default); the
compiler ``$CC`` or ``cc``.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable

__all__ = ["NativeKernel", "native_kernel", "compile_kernel", "compiled_library", "native_enabled", "set_native",
           "kernel_cache_dir"]

_FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")
_LOCK = threading.Lock()


_SWITCH: bool | None = None  # set_native(): True / False for the process, None: the environment decides


def set_native(enabled: bool | None) -> None:
    """Switch native kernels on or off for this process (None: as ``WORKBENCH_NATIVE`` says).

    Kernels compiled before stay loaded; the switch decides for the
    kernels asked for from now on.
    """
    global _SWITCH
    _SWITCH = None if enabled is None else bool(enabled)


def native_enabled() -> bool:
    """Whether native kernels are switched on (:func:`set_native`, else ``WORKBENCH_NATIVE=1``) and a compiler exists."""
    if _SWITCH is False:
        return False
    if _SWITCH is None and os.environ.get("WORKBENCH_NATIVE", "").strip().lower() not in ("1", "true", "yes", "on"):
        return False
    return _compiler() is not None


def _compiler() -> str | None:
    cc = os.environ.get("CC", "cc")
    return shutil.which(cc)


def kernel_cache_dir() -> Path:
    """Where compiled kernels are kept."""
    base = os.environ.get("WORKBENCH_CACHE")
    if base:
        return Path(base) / "kernels"
    xdg = os.environ.get("XDG_CACHE_HOME")
    cache = Path(xdg) if xdg else Path(os.path.expanduser("~")) / ".cache"
    return cache / "workbench-3prs" / "kernels"


@dataclass(frozen=True)
class NativeKernel:
    """A compiled program: ``void name(const double *in, double *out)`` in a loaded library.

    Attributes
    ----------
    name : str
        Symbol of the function.
    n_inputs, n_outputs : int
    path : Path
        The shared library.
    function : object
        The ctypes function, without argtypes: it is called with two
        ``c_double`` arrays, which ctypes passes as the pointers they are,
        with no per-call conversion.
    """

    name: str
    n_inputs: int
    n_outputs: int
    path: Path
    function: object

    def caller(self) -> Callable[..., tuple]:
        """A Python callable ``f(*inputs) -> tuple of outputs`` with its own buffers."""
        n_in, n_out = self.n_inputs, self.n_outputs
        inputs = (ctypes.c_double * n_in)()
        outputs = (ctypes.c_double * n_out)()
        fn = self.function

        def call(*args):
            inputs[:] = args
            fn(inputs, outputs)
            return tuple(outputs[:])  # the slice is one C-level copy, iterating is one call per item

        call.kernel = self
        return call


def _library_source(program, name: str) -> str:
    body = program.c_source(f"{name}_impl")
    return ("#include <math.h>\n\n" + body +
            f"\nvoid {name}(const double *in, double *out)\n{{\n    {name}_impl(in, out);\n}}\n")


@lru_cache(maxsize=64)
def _load(path: str, name: str, n_in: int, n_out: int) -> NativeKernel:
    fn = ctypes.CDLL(path)[name]
    fn.restype = None
    return NativeKernel(name, n_in, n_out, Path(path), fn)


def native_kernel(program, name: str) -> NativeKernel | None:
    """Compile (or find in the cache) and load a program as a native kernel.

    Parameters
    ----------
    program : workbench.robot.codegen.Program
    name : str
        A C identifier for the exported function.

    Returns
    -------
    NativeKernel or None
        None when native kernels are off, no compiler is found, or compiling
        fails (the caller keeps its Python function; nothing is raised).
    """
    return compile_kernel(_library_source(program, name), name, len(program.input_names), len(program.outputs))


def compile_kernel(source: str, name: str, n_inputs: int, n_outputs: int) -> NativeKernel | None:
    """Compile C source exporting ``void name(const double *in, double *out)`` (cached) and load it.

    The lower level of :func:`native_kernel`, for kernels that are more than
    one straight-line program (a Newton loop around one, say). Returns None
    like :func:`native_kernel`.
    """
    if not native_enabled():
        return None
    path = compiled_library(source, name, ("-lm",))
    if path is None:
        return None
    try:
        return _load(str(path), name, n_inputs, n_outputs)
    except OSError:
        return None


def compiled_library(source: str, name: str, libraries: tuple[str, ...] = ()) -> Path | None:
    """The shared library of C ``source`` in :func:`kernel_cache_dir`, compiled there on first use; None without it.

    Keyed by a digest of the source, the compiler and its flags; compiled into a temporary
    folder and moved into place atomically, so that parallel workers see the whole file or
    none. None when no compiler is found or compiling fails (nothing is raised). Not gated
    by :func:`native_enabled`: callers that need the switch check it themselves.
    """
    cc = _compiler()
    if cc is None:
        return None
    digest = hashlib.sha256("\0".join((source, cc, *_FLAGS, *libraries)).encode()).hexdigest()[:24]
    directory = kernel_cache_dir()
    path = directory / f"{name}-{digest}.so"
    with _LOCK:
        if not path.exists():
            try:
                directory.mkdir(parents=True, exist_ok=True)
                with tempfile.TemporaryDirectory(dir=directory) as tmp:
                    src = Path(tmp) / f"{name}.c"
                    src.write_text(source)
                    lib = Path(tmp) / f"{name}.so"
                    run = subprocess.run([cc, *_FLAGS, "-o", str(lib), str(src), *libraries],
                                         capture_output=True, text=True, timeout=300)
                    if run.returncode != 0 or not lib.exists():
                        return None
                    os.replace(lib, path)  # atomic: a parallel worker sees the whole file or none
            except (OSError, subprocess.SubprocessError):
                return None
    return path
