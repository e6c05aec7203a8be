"""One FMU instance: the protocol the workbench drives, whatever the FMI version.

:func:`open_instance` returns an :class:`FMUInstance` for a
:class:`~workbench.fmi.model_description.ModelInfo`: an
:class:`~workbench.fmi.fmi2.FMI2Instance` or an
:class:`~workbench.fmi.fmi3.FMI3Instance`. Both offer the same life cycle
(load, instantiate, set up, initialise, step, terminate, free), typed value
access, and :meth:`FMUInstance.fast_path`, the pre-bound raw calls of the
master's hot loop (:mod:`workbench.fmi.raw`).

Every FMI call that returns ``discard``, ``error`` or ``fatal`` raises
:class:`~workbench.errors.FMUError` whose one-line message carries the FMU's
own log messages. A request of the FMU to end the simulation raises
:class:`TerminationRequest` from :meth:`FMUInstance.check_step`.

fmpy is imported inside functions only, so importing this module is cheap.
"""

from __future__ import annotations

import os
import shutil
from abc import ABC, abstractmethod
from collections import deque
from pathlib import Path
from typing import Any, Callable, Sequence

from workbench.errors import FMUError
from workbench.fmi.log import one_line
from workbench.fmi.model_description import ModelInfo, VariableInfo
from workbench.fmi.raw import RawCalls
from workbench.fmi.status import WARNING, FMIStatus

__all__ = ["STATUS_LABELS", "TerminationRequest", "FMUInstance", "open_instance", "release_pythonfmu_state"]

#: Labels of the FMI status codes 0..5 (:class:`~workbench.fmi.status.FMIStatus` by name, in lower case).
STATUS_LABELS = tuple(s.name.lower() for s in FMIStatus if s <= FMIStatus.PENDING)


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


class FMUInstance(ABC):
    """One instance of a co-simulation FMU, driven through fmpy's low-level API.

    Use :func:`open_instance`, which picks the FMI 2 or FMI 3 implementation.

    Parameters
    ----------
    model : ModelInfo
        The FMU's description (from :func:`~workbench.fmi.model_description.read_model`).
    instance_name : str
        Unique name of this instance (the scenario's FMU key).
    unzip_dir : path-like, optional
        Where the FMU is (or is to be) extracted; a temporary folder when None.
        A folder that already holds the extracted FMU is used as it is.

    Attributes
    ----------
    messages : deque
        ``(status, one-line message)`` of what the FMU logged, the latest ones.
    log_categories : set of str
        The log categories the FMU used so far.
    state : str
        ``new``, ``loaded``, ``instantiated``, ``stepping``, ``terminated``,
        ``error``, ``fatal`` or ``freed``.
    """

    def __init__(self, model: ModelInfo, instance_name: str, unzip_dir: str | os.PathLike | None = None):
        self.model = model
        self.name = instance_name
        self.unzip_dir = unzip_dir
        self.slave = None  # the fmpy slave, once loaded
        self.state = "new"
        self.owned_unzip: str | None = None  # a temporary extraction folder of this instance, removed by free()
        self.messages, self.log_categories = self.new_log()
        self.names = {v.value_reference: v.name for v in model.variables}
        self.raw: RawCalls | None = None

    # -- what each FMI version provides ----------------------------------------------

    @abstractmethod
    def new_log(self) -> tuple[deque, set[str]]:
        """The (empty) message queue and category set of this instance."""

    @abstractmethod
    def new_slave(self, **kwargs):
        """The fmpy slave object of this FMI version."""

    @abstractmethod
    def instantiate_slave(self, logging_on: bool) -> None:
        """Call the FMI instantiate function."""

    @abstractmethod
    def new_fast_path(self) -> RawCalls:
        """The raw calls of this FMI version."""

    @abstractmethod
    def setup_experiment(self, start_time: float, stop_time: float | None = None) -> None:
        """Set start and stop time."""

    @abstractmethod
    def enter_initialization_mode(self) -> None:
        """Enter initialisation mode."""

    @abstractmethod
    def get_real(self, vrs: Sequence[int]) -> list[float]:
        """Return real values of the value references ``vrs``."""

    @abstractmethod
    def set_real(self, vrs: Sequence[int], values: Sequence[float]) -> None:
        """Set real values."""

    @abstractmethod
    def get_integer(self, vrs: Sequence[int]) -> list[int]:
        """Return integer values."""

    @abstractmethod
    def set_integer(self, vrs: Sequence[int], values: Sequence[int]) -> None:
        """Set integer values."""

    @abstractmethod
    def termination_request(self, status: int, t: float, h: float) -> TerminationRequest | None:
        """The request to stop that a raw doStep's ``status`` (above warning) stands for, or None."""

    # -- life cycle ---------------------------------------------------------------

    def load(self) -> None:
        """Extract the FMU and load its shared library."""
        from fmpy import extract

        try:
            given = None if self.unzip_dir is None else Path(self.unzip_dir)
            if given is not None and (given / "modelDescription.xml").is_file():
                unzip = str(given)  # already extracted (shared by instances of one FMU)
            else:
                unzip = extract(str(self.model.path), unzipdir=None if given is None else str(given))
                if given is None:
                    self.owned_unzip = unzip
            self.slave = self.new_slave(guid=self.model.guid, unzipDirectory=unzip,
                                        modelIdentifier=self.model.model_identifier, instanceName=self.name)
        except Exception as exc:
            raise FMUError(f"{self.model.path}: binaries: a shared library this platform can load ({one_line(exc)})") from None
        self.state = "loaded"

    def instantiate(self, logging_on: bool = True) -> None:
        """Instantiate the FMU with a logger that collects its messages."""
        try:
            self.instantiate_slave(logging_on)
        except Exception as exc:
            raise self.error(what="instantiate", exc=exc) from None
        self.state = "instantiated"

    def exit_initialization_mode(self) -> None:
        """Exit initialisation mode; the instance is ready to step."""
        self.call("exitInitializationMode", self.slave.exitInitializationMode)
        self.state = "stepping"

    def do_step(self, current_time: float, step_size: float) -> None:
        """One communication step (convenience path; the master uses :meth:`fast_path`)."""
        self.call(f"doStep at t={current_time:g}", self.slave.doStep, current_time, step_size)

    def terminate(self) -> None:
        """Terminate the simulation (skipped after an error or a fatal error)."""
        if self.state in ("instantiated", "stepping"):
            self.call("terminate", self.slave.terminate)
            self.state = "terminated"

    def free(self) -> None:
        """Free the instance, unload its library and remove its own extraction folder; never raises.

        A pythonfmu library's process-wide Python state is released too (:func:`release_pythonfmu_state`),
        while the library is surely loaded and the interpreter alive.
        """
        if self.slave is not None:
            try:
                if self.state != "fatal" and self.slave.component is not None:
                    free = self.slave.fmi3FreeInstance if self.model.fmi3 else self.slave.fmi2FreeInstance
                    free(self.slave.component)
                release_pythonfmu_state(self.slave.dll)
            except Exception:
                pass
            try:
                self.slave.freeLibrary()
            except Exception:
                pass
            self.slave = None
            self.raw = None
            self.state = "freed"
        if self.owned_unzip:
            shutil.rmtree(self.owned_unzip, ignore_errors=True)
            self.owned_unzip = None

    # -- values -------------------------------------------------------------------

    def get_boolean(self, vrs: Sequence[int]) -> list[bool]:
        """Return boolean values."""
        return [bool(v) for v in self.call("getBoolean", self.slave.getBoolean, list(vrs))]

    def set_boolean(self, vrs: Sequence[int], values: Sequence[bool]) -> None:
        """Set boolean values."""
        self.call("setBoolean", self.slave.setBoolean, list(vrs), [bool(v) for v in values])

    def get_string(self, vrs: Sequence[int]) -> list[str]:
        """Return string values."""
        values = self.call("getString", self.slave.getString, list(vrs))
        return [v.decode("utf-8") if isinstance(v, bytes) else v for v in values]

    def set_string(self, vrs: Sequence[int], values: Sequence[str]) -> None:
        """Set string values."""
        self.call("setString", self.slave.setString, list(vrs), [str(v) for v in values])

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

    # -- the fast path ------------------------------------------------------------

    def fast_path(self) -> RawCalls:
        """The pre-bound raw calls of this (instantiated) instance, for the master's hot loop."""
        if self.raw is None:
            self.raw = self.new_fast_path()
        return self.raw

    # -- errors -------------------------------------------------------------------

    def check(self, status: int, what: str) -> None:
        """Raise :class:`FMUError` if ``status`` (from a raw call) is discard or worse."""
        if status > WARNING:
            raise self.status_error(what, status)

    def check_step(self, status: int, t: float, h: float) -> None:
        """Check a raw doStep's status: :class:`TerminationRequest` for a request to stop, else as :meth:`check`.

        What a request to stop looks like depends on the FMI version
        (:meth:`termination_request`); any other Discard fails the run.
        """
        if status <= WARNING:
            return
        request = self.termination_request(status, t, h)
        if request is not None:
            raise request
        self.check(status, f"doStep at t={t:.9g}")

    def call(self, what: str, fn: Callable, *args, **kwargs):
        """``fn(*args, **kwargs)``, with an fmpy exception turned into :class:`FMUError` naming ``what``."""
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            raise self.error(what, exc) from None

    def error(self, what: str, exc: Exception) -> FMUError:
        """The :class:`FMUError` of an exception raised by fmpy in ``what``."""
        status = getattr(exc, "status", None)
        if status is not None:
            return self.status_error(what, int(status))
        return FMUError(self.describe(what, one_line(exc)))

    def status_error(self, what: str, status: int) -> FMUError:
        """The :class:`FMUError` of FMI status ``status`` returned by ``what`` (marks the instance failed)."""
        label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else f"status {status}"
        if status >= FMIStatus.ERROR:
            self.state = "fatal" if status == FMIStatus.FATAL else "error"
        return FMUError(self.describe(what, f"returned {label}"))

    def describe(self, what: str, problem: str) -> str:
        """One line: the FMU, the call, the problem and the FMU's latest messages."""
        msgs = [m for s, m in self.messages if s >= 1] or [m for _, m in self.messages]
        text = f"FMU '{self.name}' ({self.model.path.name}): {what}: {problem}"
        if msgs:
            text += ": " + "; ".join(msgs[-5:])
        return text

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, {self.model.path.name!r}, state={self.state!r})"


def release_pythonfmu_state(dll) -> None:
    """Drop a pythonfmu library's process-wide ``PyState`` now, not at the process's exit (a no-op for other FMUs).

    pythonfmu 0.7's runtime keeps a global ``std::shared_ptr<PyState>`` and resets it from an
    ``__attribute__((destructor))`` function (``onLibraryUnload``, which calls the exported
    ``finalizePythonInterpreter``). A library that stays loaded until the process exits (the
    first pythonfmu binary a process loads does: its C++ unique symbols keep it) has that
    shared_ptr destroyed first, by the C++ exit handlers, and then reset by the destructor
    function, which writes to the freed control block: valgrind shows the invalid access
    in ``finalizePythonInterpreter`` from ``_dl_fini``, and about one process in forty aborted
    later in ``free()`` ("corrupted double-linked list", SIGABRT, after all its work). Resetting
    it here, after the instance is freed, leaves an empty shared_ptr for both to find; instances
    still alive hold their own reference, and a new instance makes a new state.
    """
    try:
        release = dll.finalizePythonInterpreter
    except (AttributeError, ValueError):  # not a pythonfmu FMU
        return
    release.restype = None
    release()


def open_instance(model: ModelInfo, instance_name: str, unzip_dir: str | os.PathLike | None = None) -> FMUInstance:
    """A new (not yet loaded) instance of ``model``: FMI 2 or FMI 3 as its model description says.

    Parameters
    ----------
    model : ModelInfo
    instance_name : str
        Unique name of the instance.
    unzip_dir : path-like, optional
        See :class:`FMUInstance`.

    Returns
    -------
    FMUInstance
    """
    if model.fmi3:
        from workbench.fmi.fmi3 import FMI3Instance

        return FMI3Instance(model, instance_name, unzip_dir)
    from workbench.fmi.fmi2 import FMI2Instance

    return FMI2Instance(model, instance_name, unzip_dir)
