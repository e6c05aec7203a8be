"""One co-simulation end to end: FMU files resolved, the master run, results, summary and plots.

:func:`run_scenario` builds the workbench FMUs the scenario names (when
missing or outdated) and runs the master; :func:`run_file` also writes
``DIR/results.csv``, ``DIR/summary.json`` and PNG plots (:func:`write_plots`).
The FMUs run in a child process (:mod:`workbench.cosim.isolate`; ``isolate``
turns that off): a crash, an ``exit()`` or a hang past ``timeout`` inside an
FMU fails the run, it does not end the caller. The command ``workbench run``
is :mod:`workbench.cli.run`.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

__all__ = ["simulate_scenario", "run_file", "write_plots"]


def simulate_scenario(scenario, options=None):
    """Run a scenario end to end: resolve its FMUs to files, then read, check, instantiate, initialise, step, free.

    The workbench FMUs the scenario names are built here when missing or
    outdated (``options.build_missing``, into ``options.fmu_dir``), before the
    master (:class:`~workbench.cosim.master.System`) is given their paths.

    Parameters
    ----------
    scenario : Scenario
        From :func:`~workbench.cosim.scenario_file.load_scenario`.
    options : MasterOptions, optional

    Returns
    -------
    RunResult
        ``status="failed"`` (with ``error``) when an FMU failed during
        instantiation, initialisation or a step (with ``options.isolate``, also
        when it crashed, called ``exit()`` or ran past ``options.timeout``;
        ``"interrupted"`` for Ctrl-C); the samples up to then are kept.

    Raises
    ------
    ScenarioError
        When the scenario does not fit its FMUs (checked before instantiating).
    """
    import time

    import numpy as np

    from workbench.cosim.master import MasterOptions, System
    from workbench.cosim.run_result import RunResult
    from workbench.cosim.prepare import resolve_fmu_paths
    from workbench.errors import FMUError
    from workbench.fmi.child import isolation_available

    from workbench.cosim.implementation import apply_implementations

    options = MasterOptions() if options is None else options
    chosen = apply_implementations(scenario)  # native FMUs where asked for and possible
    scenario = chosen.scenario
    paths = resolve_fmu_paths(scenario, fmu_dir=options.fmu_dir, build=options.build_missing)
    if options.isolate and isolation_available():
        from workbench.cosim.isolate import run_isolated

        return _with_implementations(run_isolated(scenario, paths, options, options.timeout), chosen)
    system = System(scenario, paths, options)
    w0 = time.perf_counter()
    try:
        system.instantiate()
    except FMUError as exc:
        system.close(failed=True)
        return RunResult(scenario=scenario, time=np.zeros(0), names=system.record_names,
                         data=np.zeros((0, len(system.record_names))), status="failed", error=str(exc),
                         wall_time_s=time.perf_counter() - w0)
    return _with_implementations(system.run(), chosen)


def _with_implementations(result, chosen):
    """The run's result with which implementation of each workbench FMU ran (summary.json: ``implementations``)."""
    from dataclasses import replace

    if not chosen.used:
        return result
    metrics = {**result.metrics, "implementations": dict(chosen.used)}
    if chosen.notes:
        metrics["implementation_notes"] = list(chosen.notes)
    return replace(result, metrics=metrics)


def run_file(scenario_file: str | Path, out_dir: str | Path | None = None, *, fmu_dir: str | Path | None = None,
             build: bool = True, plots: bool = True, progress=None, isolate: bool = True,
             timeout: float | None = None) -> dict[str, Any]:
    """Run a scenario file and write its outputs; return the summary dict.

    With ``isolate`` (the default) the FMUs run in a child process
    (:mod:`workbench.cosim.isolate`): a crash, ``exit()``, a hang past
    ``timeout`` or Ctrl-C gives a failed (or interrupted) run whose results
    up to then are written.

    The output folder (``out_dir``, default ``runs/<folder name of the
    scenario's name>``) is checked and locked before anything runs
    (:func:`workbench.output_dirs.claim_output_dir`).

    Raises
    ------
    ScenarioError
        If the scenario is invalid (nothing is run or written).
    OutputError
        If the output folder cannot be used (before the run), or a write fails
        (naming the files that are complete).
    """
    from workbench.cosim.master import MasterOptions
    from workbench.cosim.result_files import write_results
    from workbench.cosim.scenario_file import load_scenario

    from workbench.cosim.result_files import estimated_output_bytes
    from workbench.cosim.ssp_import import discard_extraction
    from workbench.errors import WorkbenchError
    from workbench.output_dirs import claim_output_dir, folder_name

    scenario = load_scenario(scenario_file)
    # the output folder is checked and taken before the work: a finished run is not lost to it
    out = Path(out_dir) if out_dir else Path("runs") / folder_name(scenario.name)
    options = MasterOptions(fmu_dir=Path(fmu_dir) if fmu_dir else None, build_missing=build, progress=progress,
                            isolate=isolate, timeout=timeout)
    try:
        from workbench.cosim.master import check_memory

        check_memory(scenario, len(scenario.record))  # an input that cannot run is said before the output's room
        claim_output_dir(out, need_bytes=estimated_output_bytes(scenario))
        result = simulate_scenario(scenario, options)
    except WorkbenchError:
        discard_extraction(scenario)  # a refused SSP leaves nothing in the cache
        raise
    summary = write_results(result, out)
    if plots and len(result.time) > 1 and result.status != "interrupted":
        try:
            summary["plots"] = [p.name for p in write_plots(result, out)]
        except Exception as exc:  # a plotting problem must not hide the run's outcome
            summary["plots_error"] = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    summary["output_dir"] = str(out)
    return summary


_TAU = re.compile(r"^(tau|F|force)_?\d+$")


def write_plots(result, out_dir: str | Path) -> list[Path]:
    """Write PNG plots of a run into ``out_dir``; return their paths.

    With ``[metrics]`` (robot scenarios): reference vs actual positions per
    joint, tracking error per joint (mm) and, if recorded, actuator forces
    (variables named ``tauN``). Always: every recorded variable over time,
    one figure per FMU.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out = Path(out_dir)
    written: list[Path] = []
    t = result.time
    sc = result.scenario

    def save(fig, name: str) -> None:
        p = out / name
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)

    if sc.metrics is not None:
        ref, act = sc.metrics.reference, sc.metrics.actual
        n = len(ref)
        fig, axes = plt.subplots(n, 1, figsize=(8, 2.2 * n), sharex=True, squeeze=False)
        for k in range(n):
            ax = axes[k, 0]
            ax.plot(t, result[ref[k]] * 1000, label=f"reference {ref[k]}")
            ax.plot(t, result[act[k]] * 1000, "--", label=f"actual {act[k]}")
            ax.set_ylabel("mm")
            ax.legend(loc="best", fontsize=8)
        axes[-1, 0].set_xlabel("time (s)")
        fig.suptitle(f"{sc.name}: reference and actual positions")
        save(fig, "positions.png")

        fig, ax = plt.subplots(figsize=(8, 3.5))
        for k in range(n):
            ax.plot(t, (result[act[k]] - result[ref[k]]) * 1000, label=f"{act[k]} - {ref[k]}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("tracking error (mm)")
        ax.legend(loc="best", fontsize=8)
        ax.set_title(f"{sc.name}: tracking error per joint")
        save(fig, "tracking_error.png")

        forces = [nm for nm in result.names if _TAU.match(nm.partition(".")[2])]
        if forces:
            fig, ax = plt.subplots(figsize=(8, 3.5))
            for nm in forces:
                ax.plot(t, result[nm], label=nm)
            ax.set_xlabel("time (s)")
            ax.set_ylabel("force (N)")
            ax.legend(loc="best", fontsize=8)
            ax.set_title(f"{sc.name}: actuator forces")
            save(fig, "forces.png")

    by_fmu: dict[str, list[str]] = {}
    for nm in result.names:
        by_fmu.setdefault(nm.partition(".")[0], []).append(nm)
    for fmu, names in by_fmu.items():
        names = names[:12]  # a readable figure; every column is in results.csv
        fig, axes = plt.subplots(len(names), 1, figsize=(8, 1.8 * len(names) + 0.6), sharex=True, squeeze=False)
        for ax, nm in zip(axes[:, 0], names):
            ax.plot(t, np.asarray(result[nm]))
            ax.set_ylabel(nm.partition(".")[2], fontsize=8)
        axes[-1, 0].set_xlabel("time (s)")
        fig.suptitle(f"{sc.name}: {fmu}")
        save(fig, f"signals_{fmu}.png")
    return written
