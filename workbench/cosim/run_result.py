"""The outcome of one co-simulation run: :class:`RunResult`, its status one of :class:`RunStatus`.

One object per run, whichever path ran it (in this process, in a child
process, failed before the first step): its status, the recorded signals,
the timings, the summary (``summary.json``'s fields), and ``to_pandas()`` and
``plot()`` as python-control's ``TimeResponseData`` offers them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from workbench.cosim.scenario_types import Scenario

__all__ = ["RunResult", "RunStatus"]


class RunStatus(StrEnum):
    """How a run ended: the closed set every path of the master returns.

    A member is its string (``RunStatus.OK == "ok"``), so files and tables carry the words.
    """

    #: The stop time was reached.
    OK = "ok"
    #: An FMU asked to end the simulation: a normal end, at ``simulated_time_s``.
    TERMINATED = "terminated"
    #: An FMU failed (error, fatal, a crash, ``exit()``, a timeout) or a routed value was not finite.
    FAILED = "failed"
    #: Stopped by Ctrl-C (or a batch worker's stop request); the results up to then are kept.
    INTERRUPTED = "interrupted"


@dataclass
class RunResult:
    """Outcome of one run.

    Attributes
    ----------
    scenario : Scenario
    time : numpy.ndarray
        Recorded communication points, s.
    names : tuple of str
        Recorded variables, ``"fmu.var"``, in column order.
    data : numpy.ndarray
        Shape (len(time), len(names)).
    status : RunStatus
        ``"ok"``, ``"terminated"``, ``"failed"`` or ``"interrupted"`` (see
        :class:`RunStatus`); a string given is converted, any other word is refused.
    error : str or None
        One-line reason when failed.
    terminated_by : str or None
        The FMU that asked to terminate.
    termination : str or None
        One line saying which FMU asked to terminate, and when.
    exact : dict of str to numpy.ndarray
        The recorded integer variables as exact Python ints (object arrays,
        one value per recorded point): Int64 and UInt64 values beyond 2**53
        that ``data`` (float64) cannot hold exactly.
    warnings : tuple of str
        Problems that did not fail the run (a non-finite value in a variable
        that is only recorded), one line each.
    wall_time_s : float
        Wall time of initialisation plus the step loop.
    simulated_time_s : float
        Simulated time reached.
    real_time_factor : float
        ``simulated_time_s / loop wall time`` (> 1: faster than real time).
    steps : int
        Communication steps completed.
    do_step_time_s : float
        Wall time spent inside the FMUs' doStep calls.
    loop_time_s : float
        Wall time of the step loop.
    io_time_s : float or None
        Wall time inside the FMUs' get/set calls (only with ``MasterOptions.profile``).
    output : Path or None
        The folder ``results.csv`` and ``summary.json`` were written to, if any.
    loop : str
        Which step loop ran: ``"native"`` (C, :mod:`workbench.cosim.native_sweep`) or ``"python"``
        (:mod:`workbench.cosim.steps`); the results are the same either way.
    summary : dict
        What ``summary.json`` holds (status, timings, eq. (16)'s ``rms_error_mm``
        when the scenario has metrics); computed on first use when not written.
    """

    scenario: Scenario
    time: np.ndarray
    names: tuple[str, ...]
    data: np.ndarray
    status: RunStatus = RunStatus.OK
    error: str | None = None
    wall_time_s: float = 0.0
    simulated_time_s: float = 0.0
    real_time_factor: float = 0.0
    steps: int = 0
    do_step_time_s: float = 0.0
    loop_time_s: float = 0.0
    io_time_s: float | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    terminated_by: str | None = None
    termination: str | None = None
    exact: dict[str, np.ndarray] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    output: Path | None = None
    loop: str = "python"

    def __post_init__(self) -> None:
        self.status = RunStatus(self.status)

    @cached_property
    def summary(self) -> dict[str, Any]:
        """``summary.json``'s fields (:func:`workbench.cosim.result_files.summarize`)."""
        from workbench.cosim.result_files import summarize

        return summarize(self)

    def to_pandas(self) -> Any:
        """The recorded signals as a :class:`pandas.DataFrame`: one column per ``"fmu.variable"``, indexed by time (s)."""
        from workbench.tables import require_pandas

        pd = require_pandas()
        return pd.DataFrame(self.data, columns=list(self.names), index=pd.Index(self.time, name="time"))

    def plot(self, names: list[str] | None = None, ax: Any = None) -> Any:
        """Plot recorded signals (default: all) against time; returns the matplotlib axes."""
        from workbench.tables import axes

        ax = axes(ax)
        for name in names or self.names:
            ax.plot(self.time, self[name], label=name)
        ax.set_xlabel("time (s)")
        ax.set_title(self.scenario.name)
        ax.legend(fontsize=7)
        return ax

    @property
    def ok(self) -> bool:
        """True when the run reached the stop time."""
        return self.status == "ok"

    @property
    def succeeded(self) -> bool:
        """True when the run ended normally: at the stop time, or where an FMU asked to terminate."""
        return self.status in ("ok", "terminated")

    @property
    def overhead_share(self) -> float:
        """Share of the step loop spent outside the FMUs' doStep (the master's overhead)."""
        return 1.0 - self.do_step_time_s / self.loop_time_s if self.loop_time_s > 0 else 0.0

    @property
    def master_share(self) -> float | None:
        """Share of the loop outside every FMU call (doStep, get, set): the master's own work.

        Needs ``MasterOptions(profile=True)``; None otherwise.
        """
        if self.io_time_s is None or self.loop_time_s <= 0:
            return None
        return 1.0 - (self.do_step_time_s + self.io_time_s) / self.loop_time_s

    def __getitem__(self, name: str) -> np.ndarray:
        """Recorded values of ``"fmu.var"``; of a recorded FMI 3 array ``"fmu.y"``: shape (points, *its shape).

        An array's elements are recorded as columns ``fmu.y[1]``, ``fmu.y[2]``, ... (``fmu.A[1,1]``,
        ``fmu.A[1,2]``, ... row major): the array is those columns, reshaped (as fmpy's results give it).
        """
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            pass
        cols, indices = [], []
        for j, n in enumerate(self.names):
            if n.startswith(name + "[") and n.endswith("]"):
                parts = n[len(name) + 1:-1].split(",")
                if all(p.isdigit() for p in parts):
                    cols.append(j)
                    indices.append(tuple(int(p) for p in parts))
        if not cols or len({len(i) for i in indices}) != 1:
            raise KeyError(name)
        shape = tuple(max(i[k] for i in indices) for k in range(len(indices[0])))
        if len(cols) != int(np.prod(shape)) or sorted(indices) != indices:
            raise KeyError(f"{name} (not all of its elements are recorded, in order)")
        return self.data[:, cols].reshape((len(self.time),) + shape)

    @property
    def values(self) -> dict[str, np.ndarray]:
        """``"fmu.var"`` -> recorded values (column views)."""
        return {n: self.data[:, j] for j, n in enumerate(self.names)}
