"""The workbench as a library: load and run a scenario, identify a prototype, run a matrix, robustness, export a controller.

These are the names ``from workbench import ...`` gives (see the package's
docstring). Each function takes what it works on positionally and its typed
options as the keyword ``options`` (a frozen dataclass); it returns a result
object with named fields, ``to_pandas()`` (pandas, not installed by the
workbench) and ``plot()`` (matplotlib), except :func:`export_controller`,
which returns the :class:`~pathlib.Path` of the FMU it wrote (the README's
table says exactly what each returns). The command line
(:mod:`workbench.cli`) calls the modules these come from.
"""

from __future__ import annotations

from pathlib import Path

from workbench.batch.execute import BatchOptions, BatchResult
from workbench.cosim.master import MasterOptions
from workbench.cosim.run_result import RunResult, RunStatus
from workbench.cosim.scenario_file import load_scenario
from workbench.cosim.scenario_types import Scenario
from workbench.experiments.job import IdentifiedPrototype, IdentifyJob, identify_prototype
from workbench.fmu.export_request import ControllerExport
from workbench.fmu.portable_export import export_controller
from workbench.study.robustness_study import RobustnessOptions, RobustnessResult

__all__ = ["RunResult", "RunStatus", "MasterOptions", "BatchOptions", "BatchResult", "IdentifyJob", "IdentifiedPrototype",
           "ControllerExport", "load_scenario", "run_scenario", "identify", "run_batch", "export_controller",
           "robustness", "RobustnessOptions", "RobustnessResult"]


def run_scenario(scenario: str | Path | Scenario, output: str | Path | None = None, *,
                 options: MasterOptions = MasterOptions()) -> RunResult:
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
    RunResult
        The run's one result object (:func:`workbench.cosim.execution.simulate_scenario`'s), with ``summary`` and, when
        written, ``output`` set.
    """
    from workbench.cosim.result_files import write_results
    from workbench.cosim.execution import simulate_scenario

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    result = simulate_scenario(scenario, options)
    if output is not None:
        result.summary = write_results(result, output)
        result.output = Path(output)
    return result


def identify(prototype: str, output: str | Path | None = None, *, options: IdentifyJob | None = None) -> IdentifiedPrototype:
    """Identify Models 1, 2 (when the loop finds a feasible set) and 3 of a prototype and write them with their report.

    Parameters
    ----------
    prototype : str
        ``"1"``, ``"2"``, ``"3"``, ``"rig"`` or a prototype file.
    output : path-like, optional
        Output folder (default ``identify-<prototype>``).
    options : IdentifyJob, optional
        The job's other settings (``seed``, ``noise_level``, ``simplify``, ``reuse_data``, ``workers``, ...);
        its ``prototype`` and ``output`` are replaced by the arguments.

    Returns
    -------
    IdentifiedPrototype
    """
    from dataclasses import replace

    job = IdentifyJob(prototype=str(prototype)) if options is None else options
    return identify_prototype(replace(job, prototype=str(prototype), output=Path(output) if output else None))


def run_batch(matrix: str | Path, output: str | Path | None = None, *, options: BatchOptions = BatchOptions(),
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
        Write ``index.html`` and ``summary.csv`` (:func:`workbench.batch.batch_report.write_batch_report`).

    Returns
    -------
    BatchResult
    """
    from workbench.batch.execute import run_matrix
    from workbench.batch.matrix import load_matrix

    from workbench.output_dirs import folder_name

    out = Path(output) if output else Path("runs") / folder_name(load_matrix(matrix).name)
    result = run_matrix(matrix, out, options, only=only)
    if report:
        from workbench.batch.batch_report import write_batch_report

        write_batch_report(result)
    return result


def robustness(model_file: str | Path, output: str | Path | None = None, *,
               options: RobustnessOptions = RobustnessOptions()) -> RobustnessResult:
    """Draw parameter sets from an identified model's covariance, run PD+ with each, and write the report.

    Parameters
    ----------
    model_file : path-like
        A model file with a ``covariance`` (as ``workbench identify`` writes them).
    output : path-like, optional
        Output folder (default ``runs/robustness/<file stem>``): ``index.html``, ``robustness.json``,
        ``draws.csv``, ``sensitivity.csv`` and the batch's ``runs/``.
    options : RobustnessOptions
        Draws, seed, scenario, threshold, what to do with inconsistent draws, sensitivity, executors.

    Returns
    -------
    RobustnessResult
        ``to_pandas()``: one row per draw; ``plot()``: the RMS distribution.
    """
    from workbench.study.robustness_study import run_robustness

    out = Path(output) if output else Path("runs") / "robustness" / Path(model_file).stem
    return run_robustness(model_file, out, options)
