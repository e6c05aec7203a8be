"""A fixed reference workload that tells how fast this shared machine runs right now.

The benchmark machine is a shared 2-core virtual machine whose speed changes
by a factor of about two over minutes (other load on the host; seen in both
the interpreter's speed and in cache- and memory-bound code). Every
benchmark here prints, next to its figures, the CPU time of three fixed
workloads measured in the same process just before: pure-Python float
arithmetic, small numpy calls (like the co-simulation hot path), and a
random gather over 16 MB (cache and memory bound, like the solver's working
set once other code has run). Figures taken at different times compare after
looking at these. Run ``python bench/calibrate.py`` to print them alone.
"""

from __future__ import annotations

import math
import time

import numpy as np

__all__ = ["reference_workloads_us", "calibration_line", "exudyn_note", "bytecode_note"]

_BIG = np.arange(2_000_000, dtype=np.float64)  # 16 MB
_IDX = np.random.default_rng(0).integers(0, _BIG.size, 200_000)


def _python() -> float:
    acc, x = 0.0, 0.5
    for i in range(2000):
        x = math.sin(x + i * 1e-3) * 0.9 + 0.05
        acc += x * x
    return acc


def _numpy() -> float:
    a, acc = np.arange(12.0), 0.0
    for _ in range(200):
        acc += float(np.dot(a, np.sin(a)))
    return acc


def _memory() -> float:
    return float(np.take(_BIG, _IDX).sum())


def _best(fn, repeat: int) -> float:
    fn()
    best = math.inf
    for _ in range(repeat):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best * 1e6


def reference_workloads_us(repeat: int = 7) -> dict[str, float]:
    """Best CPU time (us) of each reference workload over ``repeat`` runs."""
    return {"python": _best(_python, repeat), "numpy": _best(_numpy, repeat), "memory": _best(_memory, repeat)}


def calibration_line() -> str:
    """One line for a benchmark's header."""
    r = reference_workloads_us()
    return (f"reference workloads (bench/calibrate.py, CPU us, lower = faster machine right now): "
            f"python {r['python']:.0f}, numpy {r['numpy']:.0f}, memory {r['memory']:.0f}; {exudyn_note()}"
            f"{bytecode_note()}")


def bytecode_note() -> str:
    """A warning when the workbench's modules have no cached bytecode and none will be written.

    With ``PYTHONDONTWRITEBYTECODE`` set and no ``__pycache__`` beside the
    sources, every process a benchmark starts (the simulation workers, the
    isolated runs) compiles the workbench's ~150 modules again: about 0.15 s
    of CPU time each, which a user's installation does not pay.
    """
    import sys
    from pathlib import Path

    import workbench

    root = Path(workbench.__file__).resolve().parent
    if sys.flags.dont_write_bytecode and not any(root.glob("__pycache__/*.pyc")):
        return ("; no cached bytecode (PYTHONDONTWRITEBYTECODE is set): every process compiles the workbench's "
                "modules, unset it for a user's figures")
    return ""


def exudyn_note() -> str:
    """Which of Exudyn's compiled modules the plant runs on (loaded in this process, or asked for by the environment)."""
    import os

    from workbench.plant.exudyn_import import EXUDYN_CHOICE_VARIABLE, exudyn_module

    loaded = exudyn_module()
    if loaded:
        return f"Exudyn module {loaded}"
    return f"Exudyn module: {os.environ.get(EXUDYN_CHOICE_VARIABLE, '') or 'fast'} ({EXUDYN_CHOICE_VARIABLE})"


if __name__ == "__main__":
    print(calibration_line())
