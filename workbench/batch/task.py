"""One run of a batch: the task a worker gets, the outcome it records in ``run.json``, and running it.

:func:`execute_run` runs in a worker process (local or Dask): it loads the
run's scenario, steps it (in a child process of the worker unless the task
says otherwise), writes ``results.csv`` and ``summary.json`` and, last,
``run.json``. It never raises: a failure is an outcome with its reason.
"""

from __future__ import annotations

import json
import os
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path

from workbench.errors import WorkbenchError

__all__ = ["RunTask", "RunOutcome", "execute_run", "read_outcome", "write_outcome", "one_line_capped"]


@dataclass(frozen=True)
class RunTask:
    """What a worker needs to run one run (picklable, paths absolute)."""

    run_id: str
    scenario_file: str
    out_dir: str
    fmu_dir: str
    coords: tuple[tuple[str, str], ...]
    scenario_hash: str
    timeout: float | None = None
    isolate: bool = True


@dataclass(frozen=True)
class RunOutcome:
    """The outcome of one run, as recorded in its ``run.json``.

    Attributes
    ----------
    run_id : str
    coords : dict
        Axis name -> value name.
    scenario_hash : str
    status : str
        ``"ok"`` or ``"failed"``.
    error : str
        The reason when failed, else ``""``.
    rms_error_mm, max_error_mm : float or None
        Eq. (16) over the run, mm.
    wall_time_s, real_time_factor : float or None
    skipped : bool
        Reused from an earlier call (not run now).
    warnings : str
        What the run warned about (a recorded NaN, a clamped value), one line, ``""`` when nothing.
    """

    run_id: str
    coords: dict
    scenario_hash: str
    status: str
    error: str = ""
    rms_error_mm: float | None = None
    max_error_mm: float | None = None
    wall_time_s: float | None = None
    real_time_factor: float | None = None
    skipped: bool = False
    warnings: str = ""


def one_line_capped(text: str) -> str:
    """``text`` as one line (its non-empty lines joined by ``|``), at most 2000 characters."""
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    return " | ".join(lines)[:2000] if lines else ""


def write_outcome(out_dir: Path, outcome: RunOutcome) -> None:
    """Write ``out_dir/run.json`` atomically (a run counts as done only once it is there)."""
    d = asdict(outcome)
    d.pop("skipped")
    tmp = out_dir / f"run.json.{os.getpid()}"
    try:
        tmp.write_text(json.dumps(d, indent=2) + "\n")
        os.replace(tmp, out_dir / "run.json")
    except OSError:
        tmp.unlink(missing_ok=True)  # a full disk: no half-written record left behind
        raise


def read_outcome(out_dir: str | Path) -> RunOutcome | None:
    """The outcome recorded in ``out_dir/run.json``, or None when there is none."""
    p = Path(out_dir) / "run.json"
    try:
        d = json.loads(p.read_text())
        if not isinstance(d, dict):
            return None
        return RunOutcome(**d)
    except (OSError, ValueError, TypeError):
        return None


def execute_run(task: RunTask) -> RunOutcome:
    """Run one run in this process and record it; never raises (a failure is an outcome).

    Parameters
    ----------
    task : RunTask

    Returns
    -------
    RunOutcome
    """
    out = Path(task.out_dir)
    coords = dict(task.coords)
    from workbench.cosim.isolate import enable_warm_up, stop_raises, stop_requested

    enable_warm_up()  # a worker runs many runs: keep what their children import (Exudyn, the control laws)
    if stop_requested():  # this worker got Ctrl-C: start nothing more
        return RunOutcome(task.run_id, coords, task.scenario_hash, "interrupted", "not run: the batch was interrupted")
    for stale in ("run.json", "results.csv", "summary.json"):
        (out / stale).unlink(missing_ok=True)
    try:
        from workbench.cosim.master import MasterOptions
        from workbench.cosim.execution import simulate_scenario
        from workbench.cosim.result_files import write_results
        from workbench.cosim.scenario_file import load_scenario

        scenario = load_scenario(task.scenario_file)
        # in a child process of this worker: a crash, exit() or hang inside an FMU fails this run only
        options = MasterOptions(fmu_dir=Path(task.fmu_dir), build_missing=False, isolate=task.isolate,
                                timeout=task.timeout)
        if task.isolate:
            result = simulate_scenario(scenario, options)
        else:  # in this process: a stop request (Ctrl-C, SIGTERM, SIGHUP) ends the run as interrupted, with its rows
            with stop_raises():
                result = simulate_scenario(scenario, options)
        summary = write_results(result, out)
        outcome = RunOutcome(
            task.run_id, coords, task.scenario_hash, summary["status"],
            one_line_capped(summary.get("error", "")) if summary["status"] not in ("ok", "terminated") else "",
            summary.get("rms_error_mm"), summary.get("max_error_mm"), summary.get("wall_time_s"),
            summary.get("real_time_factor"), warnings=one_line_capped(" | ".join(summary.get("warnings", []))),
        )
    except WorkbenchError as exc:
        outcome = RunOutcome(task.run_id, coords, task.scenario_hash, "failed", one_line_capped(str(exc)))
    except KeyboardInterrupt:  # a stop request outside the master's loop (setting up or summing up): no rows
        from workbench.termination import describe

        outcome = RunOutcome(task.run_id, coords, task.scenario_hash, "interrupted",
                             f"interrupted ({describe()}) before the run had results")
    except Exception as exc:  # a bug or a crash inside an FMU must not stop the other runs
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" (at {tb[-1].filename}:{tb[-1].lineno})" if tb else ""
        outcome = RunOutcome(task.run_id, coords, task.scenario_hash, "failed",
                             one_line_capped(f"{type(exc).__name__}: {exc}{where}"))
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_outcome(out, outcome)
    except OSError as exc:  # the batch folder failed under the run (no space left): said, not raised
        from workbench.output_dirs import describe_os_error

        outcome = RunOutcome(task.run_id, coords, task.scenario_hash, "failed",
                             one_line_capped(f"{out}: writing run.json failed ({describe_os_error(exc)}); "
                                      f"the run ended {outcome.status}"))
    return outcome
