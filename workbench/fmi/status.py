"""FMI status codes by name: :class:`FMIStatus` (FMI 2 and FMI 3 share the values 0-4).

The raw calls of the hot path (:mod:`workbench.fmi.raw`) return plain ints; the master compares them with
``status > WARNING`` (:data:`WARNING` is ``int(FMIStatus.WARNING)``, a plain int so that the comparison
costs what a literal costs). :attr:`FMIStatus.TERMINATE` is not an FMI value: the FMI 3 stepper returns it
when the FMU set ``terminateSimulation``, above every FMI status so that the same one test catches it.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["FMIStatus", "WARNING", "status_label"]


class FMIStatus(IntEnum):
    """``fmi2Status`` / ``fmi3Status`` (``fmi2Pending`` is FMI 2 only), plus the workbench's terminate request."""

    OK = 0
    WARNING = 1
    DISCARD = 2
    ERROR = 3
    FATAL = 4
    PENDING = 5
    #: Not an FMI status: the FMI 3 stepper's "the FMU asked to terminate" (see :mod:`workbench.fmi.raw`).
    TERMINATE = 16


#: Statuses above this one stop the run's normal course (discard, error, fatal, a terminate request).
WARNING = int(FMIStatus.WARNING)


def status_label(status: int) -> str:
    """``"ok"``, ``"warning"``, ... for an FMI status code; ``"status N"`` for a value FMI does not define."""
    try:
        return FMIStatus(status).name.lower()
    except ValueError:
        return f"status {status}"
