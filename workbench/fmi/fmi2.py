"""The FMI 2.0 implementation of :class:`~workbench.fmi.instance.FMUInstance`.

FMI 2 specifics: one logger callback for every instance
(:data:`workbench.fmi.log.HUB`), ``setupExperiment`` before initialisation,
Real and Integer value access, and a request to stop that is a Discard with
``fmi2GetBooleanStatus(fmi2Terminated)`` true.
"""

from __future__ import annotations

from collections import deque
from typing import Sequence

from workbench.fmi.instance import FMUInstance, TerminationRequest
from workbench.fmi.log import HUB
from workbench.fmi.raw import RawCalls2
from workbench.fmi.status import FMIStatus

__all__ = ["FMI2Instance"]

#: ``fmi2StatusKind`` values of FMI 2.
_FMI2_LAST_SUCCESSFUL_TIME = 2
_FMI2_TERMINATED = 3


class FMI2Instance(FMUInstance):
    """One instance of an FMI 2.0 co-simulation FMU (see :class:`~workbench.fmi.instance.FMUInstance`)."""

    def new_log(self) -> tuple[deque, set[str]]:
        return HUB.queue(self.name), HUB.category_set(self.name)

    def new_slave(self, **kwargs):
        from fmpy.fmi2 import FMU2Slave

        return FMU2Slave(**kwargs)

    def instantiate_slave(self, logging_on: bool) -> None:
        self.slave.instantiate(callbacks=HUB.fmi2_callbacks(), loggingOn=logging_on)

    def new_fast_path(self) -> RawCalls2:
        return RawCalls2(self.slave)

    def setup_experiment(self, start_time: float, stop_time: float | None = None) -> None:
        """Set start and stop time (``fmi2SetupExperiment``)."""
        self.call("setupExperiment", self.slave.setupExperiment, startTime=float(start_time), stopTime=stop_time)

    def enter_initialization_mode(self) -> None:
        """Enter initialisation mode."""
        self.call("enterInitializationMode", self.slave.enterInitializationMode)

    def get_real(self, vrs: Sequence[int]) -> list[float]:
        """Return real values of the value references ``vrs``."""
        return self.call("getReal", self.slave.getReal, list(vrs))

    def set_real(self, vrs: Sequence[int], values: Sequence[float]) -> None:
        """Set real values."""
        self.call("setReal", self.slave.setReal, list(vrs), [float(v) for v in values])

    def get_integer(self, vrs: Sequence[int]) -> list[int]:
        """Return integer values."""
        return self.call("getInteger", self.slave.getInteger, list(vrs))

    def set_integer(self, vrs: Sequence[int], values: Sequence[int]) -> None:
        """Set integer values."""
        self.call("setInteger", self.slave.setInteger, list(vrs), [int(v) for v in values])

    def termination_request(self, status: int, t: float, h: float) -> TerminationRequest | None:
        """A Discard with ``fmi2Terminated`` true and no error logged is a request to stop.

        pythonfmu reports ``fmi2Terminated`` after every discarded step; a
        discard that the FMU explained with an error message is a failure, not
        a request to stop. ``fmi2LastSuccessfulTime`` is the time reached.
        """
        if status != FMIStatus.DISCARD:
            return None
        try:
            terminated = bool(self.slave.getBooleanStatus(_FMI2_TERMINATED))
        except Exception:  # an FMU that cannot say has not asked
            terminated = False
        if not terminated or any(level >= FMIStatus.ERROR for level, _ in self.messages):
            return None
        try:
            last = float(self.slave.getRealStatus(_FMI2_LAST_SUCCESSFUL_TIME))
        except Exception:
            last = t + h
        return TerminationRequest(self, last, t + h)
