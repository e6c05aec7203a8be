"""The workbench as a library: load and run a scenario, identify a prototype, run a matrix, export a controller.

These are the functions ``from workbench import ...`` gives (see the package's
docstring); each takes typed options and returns a result object with
named fields, ``to_pandas()`` (pandas, not installed by the workbench) and
``plot()`` (matplotlib). The command line (:mod:`workbench.cli`) calls the
same functions' modules.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workbench.batch.execute import BatchOptions, BatchResult
from workbench.cosim.master import MasterOptions
from workbench.cosim.outcome import RunResult
from workbench.cosim.scenario import load_scenario
from workbench.cosim.scenario_types import Scenario
from workbench.experiments.job import IdentifiedPrototype, IdentifyJob, identify_prototype

__all__ = ["ScenarioRun", "load_scenario", "run_scenario", "identify", "run_batch"]


@dataclass(frozen=True)
class ScenarioRun:
    """One co-simulation run.

    Attributes
    ----------
    result : RunResult
        The master's result: status, recorded time and signals, timings.
    summary : dict
        What ``summary.json`` holds (status, timings, eq. (16)'s ``rms_error_mm`` when the scenario has metrics).
    output : Path or None
        The folder the results were written to, if any.
    """

    result: RunResult
    summary: dict[str, Any]
    output: Path | None = None

    @property
    def status(self) -> str:
        """``"ok"``, ``"terminated"`` or ``"failed"`` (see :class:`~workbench.cosim.master.RunResult`)."""
        return self.result.status

    def to_pandas(self):
        """The recorded signals as a :class:`pandas.DataFrame`: one column per ``"fmu.variable"``, indexed by time (s)."""
        from workbench.tables import require_pandas

        pd = require_pandas()
        return pd.DataFrame(self.result.data, columns=list(self.result.names),
                            index=pd.Index(self.result.time, name="time"))

    def plot(self, names: list[str] | None = None, ax=None):
        """Plot recorded signals (default: all) against time; returns the matplotlib axes."""
        from workbench.tables import axes

        ax = axes(ax)
        for name in names or self.result.names:
            ax.plot(self.result.time, self.result[name], label=name)
        ax.set_xlabel("time (s)")
        ax.set_title(self.result.scenario.name)
        ax.legend(fontsize=7)
        return ax


def run_scenario(scenario: str | Path | Scenario, output: str | Path | None = None, *,
                 options: MasterOptions = MasterOptions()) -> ScenarioRun:
    """Run a scenario (a file, or one :func:`load_scenario` read) and, given ``output``, write its results there.

    Parameters
    ----------
    scenario : path-like or Scenario
    output : path-like, optional
        Folder for ``results.csv`` and ``summary.json``; nothing is written without it.
    options : MasterOptions
        The master's options (FMU folder, crash isolation, timeout, ...).

    Returns
    -------
    ScenarioRun
    """
    from workbench.cosim.run import run_scenario as run_master
    from workbench.cosim.results import summarize, write_results

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    result = run_master(scenario, options)
    if output is None:
        return ScenarioRun(result, summarize(result))
    return ScenarioRun(result, write_results(result, output), Path(output))


def identify(prototype: str, output: str | Path | None = None, **job: Any) -> IdentifiedPrototype:
    """Identify Models 1, 2 (when the loop finds a feasible set) and 3 of a prototype and write them with their report.

    Parameters
    ----------
    prototype : str
        ``"1"``, ``"2"``, ``"3"``, ``"rig"`` or a prototype file.
    output : path-like, optional
        Output folder (default ``identify-<prototype>``).
    **job
        The other fields of :class:`~workbench.experiments.job.IdentifyJob`
        (``seed``, ``noise_level``, ``simplify``, ``reuse_data``, ``workers``, ...).

    Returns
    -------
    IdentifiedPrototype
    """
    return identify_prototype(IdentifyJob(prototype=str(prototype), output=Path(output) if output else None, **job))


def run_batch(matrix: str | Path, output: str | Path | None = None, options: BatchOptions = BatchOptions(), *,
              only: dict[str, list[str]] | None = None, report: bool = True) -> BatchResult:
    """Run a matrix file's runs that have no results yet, then (``report``) write its generic report.

    Parameters
    ----------
    matrix : path-like
    output : path-like, optional
        Output folder (default ``runs/<matrix name>``).
    options : BatchOptions
    only : dict, optional
        Axis -> value names to keep.
    report : bool
        Write ``index.html`` and ``summary.csv`` (:func:`workbench.batch.report.write_report`).

    Returns
    -------
    BatchResult
    """
    from workbench.batch.execute import run_batch as run_matrix
    from workbench.batch.matrix import load_matrix

    out = Path(output) if output else Path("runs") / load_matrix(matrix).name
    result = run_matrix(matrix, out, options, only=only)
    if report:
        from workbench.batch.report import write_report

        write_report(result)
    return result
