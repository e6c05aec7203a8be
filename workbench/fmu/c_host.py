"""A plain C host for native controller FMUs: steps the binary with no Python in the process.

:func:`build_c_host` compiles a small C program that ``dlopen``s a native
controller FMU's binary (see :mod:`workbench.fmu.native_build`), instantiates it,
feeds it recorded inputs (15 numbers per line: q, dq, qd, dqd, ddqd), writes
the forces it returns (3 per line) and prints the time per ``fmi2DoStep``.
The tests use it to show the FMU needs no Python; ``bench/controller.py``
uses it to time the native controller.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from workbench.errors import FMUError

__all__ = ["c_host_source", "build_c_host"]


def c_host_source() -> str:
    """The host's C source, ``c_host.c`` next to this module."""
    from importlib.resources import files

    return (files("workbench.fmu") / "c_host.c").read_text()



def build_c_host(directory: str | Path, compiler: str = "gcc") -> Path:
    """Compile the C host into ``directory`` and return the executable's path."""
    import fmpy

    if shutil.which(compiler) is None:
        raise FMUError(f"C host: the C compiler {compiler!r} is not on PATH")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    src = directory / "c_host.c"
    src.write_text(c_host_source())
    exe = directory / "c_host"
    run = subprocess.run([compiler, "-O2", "-std=c99", "-I", str(Path(fmpy.__file__).parent / "c-code"), "-o", str(exe),
                          str(src), "-ldl"], capture_output=True, text=True)
    if run.returncode != 0:
        raise FMUError(f"C host: {compiler} failed: {run.stderr.strip()[-300:]}")
    return exe
