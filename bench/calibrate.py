"""A fixed reference workload that tells how fast this shared machine runs right now.

The benchmark machine is a shared 2-core virtual machine whose speed changes
by a factor of about two over minutes (other load on the host). Every
benchmark here prints, next to its figures, the CPU time of this fixed
workload (pure-Python float arithmetic and small numpy calls, like the
co-simulation hot path), measured in the same process just before: figures
taken at different times compare after scaling by it. Run
``python bench/calibrate.py`` to print it alone.
"""

from __future__ import annotations

import math
import time

import numpy as np

__all__ = ["reference_workload_us", "calibration_line"]


def _workload() -> float:
    acc = 0.0
    x = 0.5
    for i in range(2000):
        x = math.sin(x + i * 1e-3) * 0.9 + 0.05
        acc += x * x
    a = np.arange(12.0)
    for _ in range(200):
        acc += float(np.dot(a, np.sin(a)))
    return acc


def reference_workload_us(repeat: int = 7) -> float:
    """Best CPU time (us) of the reference workload over ``repeat`` runs."""
    _workload()
    best = math.inf
    for _ in range(repeat):
        c0 = time.process_time()
        _workload()
        best = min(best, time.process_time() - c0)
    return best * 1e6


def calibration_line() -> str:
    """One line for a benchmark's header."""
    return f"reference workload {reference_workload_us():.0f} us CPU (bench/calibrate.py; lower = faster machine right now)"


if __name__ == "__main__":
    print(calibration_line())
