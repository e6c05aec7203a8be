"""Results of a run on disk: ``results.csv``, ``summary.json`` and the tracking-error metrics of eq. (16).

``results.csv`` has a header ``time,fmu.var,...`` and one row per recorded
communication point, written with ``repr``-exact floats (17 significant
digits) so that the same run gives a byte-identical file and fmpy's
``read_csv`` or pandas read it back exactly.

``summary.json`` holds: ``scenario``, ``status``,
``error`` (when failed), ``rms_error_mm``, ``max_error_mm`` (when the scenario
has ``[metrics]``), ``wall_time_s``, ``real_time_factor``, ``seed`` and the
versions of the workbench, fmpy and numpy, plus any metrics a hook adds.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

__all__ = [
    "tracking_error_metrics",
    "summarize",
    "write_csv",
    "write_summary",
    "write_results",
    "versions",
    "MetricsHook",
    "estimated_output_bytes",
    "model_warnings",
]

#: A metrics hook takes a RunResult and returns extra summary fields.
MetricsHook = Callable[[Any], dict]


def tracking_error_metrics(actual: np.ndarray, reference: np.ndarray) -> dict[str, Any]:
    """RMS and maximum tracking error of eq. (16), in mm.

    Parameters
    ----------
    actual, reference : numpy.ndarray
        Shape (n_samples, n_joints), in m.

    Returns
    -------
    dict
        ``rms_error_mm = 1000 * sqrt(mean over samples and joints of (actual - reference)^2)``,
        ``max_error_mm = 1000 * max |actual - reference|`` and
        ``rms_error_mm_per_joint`` (list). NaN when there are no samples.
    """
    actual = np.asarray(actual, dtype=float)
    reference = np.asarray(reference, dtype=float)
    if actual.shape != reference.shape:
        raise ValueError(f"actual {actual.shape} and reference {reference.shape} differ in shape")
    if actual.size == 0:
        return {"rms_error_mm": math.nan, "max_error_mm": math.nan, "rms_error_mm_per_joint": []}
    e = actual - reference
    return {
        "rms_error_mm": float(np.sqrt(np.mean(e**2)) * 1000.0),
        "max_error_mm": float(np.max(np.abs(e)) * 1000.0),
        "rms_error_mm_per_joint": [float(x) for x in np.sqrt(np.mean(e**2, axis=0)) * 1000.0],
    }


def versions() -> dict[str, str]:
    """Versions of the workbench (its installed distribution's), fmpy and numpy (and Python)."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    out = {"workbench": "unknown", "numpy": np.__version__, "python": platform.python_version()}
    for pkg in ("workbench", "fmpy", "pythonfmu"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:  # pragma: no cover
            out[pkg] = "unknown"
    return out


def _finite(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def summarize(result, hooks: Iterable[MetricsHook] = ()) -> dict[str, Any]:
    """Return the summary of a :class:`~workbench.cosim.run_result.RunResult` as a JSON-ready dict."""
    sc = result.scenario
    summary: dict[str, Any] = {
        "scenario": sc.name,
        "scenario_file": str(sc.path),
        "status": result.status,
    }
    if result.error:
        summary["error"] = result.error
    warnings = [*getattr(result, "warnings", ()), *model_warnings(sc)]
    if warnings:
        summary["warnings"] = warnings
    if getattr(result, "termination", None):
        summary["termination"] = result.termination
        summary["terminated_by"] = result.terminated_by
    summary.update(
        {
            "start": sc.start,
            "stop": sc.stop,
            "step": sc.step,
            "algorithm": sc.algorithm,
            "seed": sc.seed,
            "simulated_time_s": result.simulated_time_s,
            "steps": result.steps,
            "wall_time_s": result.wall_time_s,
            # simulated time over the run's wall time (instantiation and initialisation included)
            "real_time_factor": _finite(result.simulated_time_s / result.wall_time_s
                                        if result.wall_time_s > 0 else 0.0),
            # the same over the step loop alone (RunResult.real_time_factor)
            "loop_real_time_factor": _finite(result.real_time_factor),
            "master_overhead_share": _finite(result.overhead_share),
            "samples": int(len(result.time)),
        }
    )
    if sc.metrics is not None and all(n in result.names for n in (*sc.metrics.reference, *sc.metrics.actual)):
        ref = np.column_stack([result[n] for n in sc.metrics.reference]) if len(result.time) else np.zeros((0, len(sc.metrics.reference)))
        act = np.column_stack([result[n] for n in sc.metrics.actual]) if len(result.time) else np.zeros((0, len(sc.metrics.actual)))
        m = tracking_error_metrics(act, ref)
        summary.update({k: (_finite(v) if isinstance(v, float) else v) for k, v in m.items()})
        summary["metrics_reference"] = list(sc.metrics.reference)
        summary["metrics_actual"] = list(sc.metrics.actual)
    summary.update(result.metrics)
    for hook in hooks:
        summary.update(hook(result))
    summary["versions"] = versions()
    return summary


def write_csv(path: str | os.PathLike, time: np.ndarray, names: Sequence[str], data: np.ndarray,
              exact: dict[str, np.ndarray] | None = None) -> Path:
    """Write ``time`` and the columns of ``data`` as CSV with header ``time,<names>``.

    ``exact`` (name -> integer values) replaces those columns with their exact
    integers (Int64 and UInt64 values beyond 2**53 included).
    """
    path = Path(path)
    header = ",".join(["time", *names])
    table = np.column_stack([np.asarray(time, dtype=float), np.asarray(data, dtype=float).reshape(len(time), len(names))])
    exact = {n: v for n, v in (exact or {}).items() if n in names and len(v) == len(time)}
    with open(path, "w", newline="\n") as fh:
        fh.write(header + "\n")
        if len(table) and not exact:
            np.savetxt(fh, table, delimiter=",", fmt="%.17g")
        elif len(table):
            cols = [np.char.mod("%.17g", table[:, 0])]
            for j, n in enumerate(names):
                cols.append(np.array([str(int(x)) for x in exact[n]]) if n in exact
                            else np.char.mod("%.17g", table[:, j + 1]))
            for row in zip(*cols):
                fh.write(",".join(row) + "\n")
    return path


def write_summary(path: str | os.PathLike, summary: dict[str, Any]) -> Path:
    """Write a summary dict as indented JSON (NaN written as null)."""
    path = Path(path)

    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        if isinstance(v, np.generic):
            return clean(v.item())
        return v

    path.write_text(json.dumps(clean(summary), indent=2) + "\n")
    return path


def model_warnings(scenario) -> list[str]:
    """What the scenario's model files say of themselves: one that runs although its M(q), J included, is
    indefinite (``allow_nonphysical = true``, :mod:`workbench.robot.physical`)."""
    from workbench.cosim.scenario_types import FILE_PARAMETERS

    out = []
    for f in scenario.fmus:
        for k, v in f.parameters:
            if f.builtin and FILE_PARAMETERS.get((f.source, k)) == "model" and isinstance(v, str):
                try:
                    with open(v, "rb") as fh:
                        if b"allow_nonphysical" not in fh.read(1 << 22):
                            continue
                except OSError:
                    continue
                from workbench.robot.physical import nonphysical_note

                note = nonphysical_note(v)
                if note:
                    out.append(note)
    return out


def estimated_output_bytes(scenario) -> int:
    """About how many bytes ``results.csv`` of a scenario takes (24 per value; a wildcard counts as one column)."""
    from workbench.cosim.scenario_types import n_steps

    rows = n_steps(scenario.start, scenario.stop, scenario.step) // max(1, scenario.record_every) + 1
    return int(rows * (1 + len(scenario.record)) * 24)


def write_results(result, out_dir: str | os.PathLike, hooks: Iterable[MetricsHook] = ()) -> dict[str, Any]:
    """Write ``out_dir/results.csv`` and ``out_dir/summary.json``; return the summary.

    Raises
    ------
    OutputError
        When a write fails (no space left, an I/O error): one line naming the
        folder, the reason and which files are complete.
    """
    from workbench.output_dirs import OutputError, OutputWriter, describe_os_error

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out}: output folder: a folder that can be made ({describe_os_error(exc)})") from None
    writer = OutputWriter(out)
    summary = summarize(result, hooks)
    rows = f"the run itself ended {summary['status']} with {len(result.time)} rows"
    writer.write("results.csv", lambda p: write_csv(p, result.time, result.names, result.data,
                                                     getattr(result, "exact", None)), rows)
    writer.write("summary.json", lambda p: write_summary(p, summary), rows)
    return summary
