"""The FMI 3.0 implementation of :class:`~workbench.fmi.instance.FMUInstance`.

FMI 3 specifics: a logger callback per instance, start and stop time given
at enter-initialisation, one get/set function per value type (Float64,
Float32, Int8 .. UInt64; enumerations are Int64), and a request to stop that
is the ``terminateSimulation`` flag of ``fmi3DoStep`` (the stepper of
:class:`~workbench.fmi.raw.RawCalls3` returns
:data:`~workbench.fmi.raw.STATUS_TERMINATE` for it).
"""

from __future__ import annotations

from collections import deque
from typing import Callable, Sequence

from workbench.fmi.instance import FMUInstance, TerminationRequest
from workbench.fmi.log import MAX_MESSAGES, one_line
from workbench.fmi.model_description import access_type
from workbench.fmi.raw import STATUS_TERMINATE, RawCalls3

__all__ = ["FMI3Instance"]


class FMI3Instance(FMUInstance):
    """One instance of an FMI 3.0 co-simulation FMU (see :class:`~workbench.fmi.instance.FMUInstance`)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # one get/set function per type: the access type of each value reference
        self.access = {v.value_reference: access_type(v.type) for v in self.model.variables}
        self.start_time, self.stop_time = 0.0, None

    def new_log(self) -> tuple[deque, set[str]]:
        return deque(maxlen=MAX_MESSAGES), set()

    def new_slave(self, **kwargs):
        from fmpy.fmi3 import FMU3Slave

        return FMU3Slave(**kwargs)

    def instantiate_slave(self, logging_on: bool) -> None:
        self.slave.instantiate(loggingOn=logging_on, logMessage=self.log3)

    def log3(self, env, status, category, message) -> None:
        """The instance's logger callback."""
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        self.messages.append((int(status), one_line(text)))
        self.log_categories.add(category.decode("utf-8", "replace") if isinstance(category, bytes) else str(category or ""))

    def new_fast_path(self) -> RawCalls3:
        return RawCalls3(self.slave, self.access, self.names, self.messages)

    def setup_experiment(self, start_time: float, stop_time: float | None = None) -> None:
        """Keep start and stop time for :meth:`enter_initialization_mode` (FMI 3 takes them there)."""
        self.start_time, self.stop_time = float(start_time), stop_time

    def enter_initialization_mode(self) -> None:
        """Enter initialisation mode with the start and stop time."""
        self.call("enterInitializationMode", self.slave.enterInitializationMode,
                  startTime=self.start_time, stopTime=self.stop_time)

    def groups(self, vrs: Sequence[int], default: str) -> dict[str, list[int]]:
        """Positions in ``vrs`` grouped by access type (``Float64``, ``UInt64``, ...)."""
        out: dict[str, list[int]] = {}
        for i, vr in enumerate(vrs):
            out.setdefault(self.access.get(vr, default), []).append(i)
        return out

    def get_typed(self, what: str, vrs: Sequence[int], default: str, cast: Callable) -> list:
        """Values of ``vrs``, read with one call per access type."""
        vrs = list(vrs)
        out: list = [None] * len(vrs)
        for typ, pos in self.groups(vrs, default).items():
            values = self.call(what, getattr(self.slave, f"get{typ}"), [vrs[i] for i in pos])
            for i, v in zip(pos, values):
                out[i] = cast(v)
        return out

    def set_typed(self, what: str, vrs: Sequence[int], values: Sequence, default: str) -> None:
        """Set ``vrs`` with one call per access type."""
        vrs = list(vrs)
        for typ, pos in self.groups(vrs, default).items():
            self.call(what, getattr(self.slave, f"set{typ}"), [vrs[i] for i in pos], [values[i] for i in pos])

    def get_real(self, vrs: Sequence[int]) -> list[float]:
        """Return real values (Float64 or Float32)."""
        return self.get_typed("getReal", vrs, "Float64", float)

    def set_real(self, vrs: Sequence[int], values: Sequence[float]) -> None:
        """Set real values (Float64 or Float32)."""
        self.set_typed("setReal", vrs, [float(v) for v in values], "Float64")

    def get_integer(self, vrs: Sequence[int]) -> list[int]:
        """Return integer values, each with its own type (Int8 .. UInt64, enumerations Int64)."""
        return self.get_typed("getInteger", vrs, "Int32", int)

    def set_integer(self, vrs: Sequence[int], values: Sequence[int]) -> None:
        """Set integer values, each with its own type."""
        self.set_typed("setInteger", vrs, [int(v) for v in values], "Int32")

    def termination_request(self, status: int, t: float, h: float) -> TerminationRequest | None:
        """The stepper's :data:`~workbench.fmi.raw.STATUS_TERMINATE` is a request to stop.

        The time reached is the FMU's ``lastSuccessfulTime`` (the end of the
        step when it gives none past ``t``).
        """
        if status != STATUS_TERMINATE:
            return None
        last = float(self.raw.last_time.value) if self.raw is not None else t + h
        return TerminationRequest(self, last if last > t else t + h, t + h)
