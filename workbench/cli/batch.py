"""The ``workbench batch`` subcommand: run a matrix of scenarios and write its report.

``workbench batch MATRIX -o DIR [--workers N] [--scheduler ADDRESS]`` runs a
matrix file (format in :mod:`workbench.batch.matrix`) and writes
``DIR/index.html``, ``DIR/summary.csv`` and the tables (the paper's study
is ``workbench study``, :mod:`workbench.cli.study`). Exit status: 0 when every run succeeded, 1 when some failed (the report
lists them), 2 for a bad matrix or an unreachable scheduler.
"""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["add_subcommand", "add_run_options", "batch_main", "parse_only", "workers_option", "timeout_option"]


def workers_option(text: str) -> int:
    import argparse

    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a whole number of worker processes >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"a number of worker processes >= 1, got {n}")
    return n


def timeout_option(text: str) -> float:
    from workbench.cli.run import timeout_seconds

    return timeout_seconds(text)


def add_run_options(p) -> None:
    """The options of a matrix run, shared by ``batch`` and ``study``: workers, scheduler, selection, timeouts."""
    p.add_argument("--workers", type=workers_option, default=2, help="local worker processes (default 2, at least 1)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a Dask distributed cluster at ADDRESS (tcp://host:8786) instead")
    p.add_argument("--only", action="append", default=[], metavar="AXIS=V1,V2",
                   help="keep only these values of an axis (repeatable), e.g. --only seed=0")
    p.add_argument("--force", action="store_true", help="rerun runs that already have results")
    p.add_argument("--fmu-dir", default=None,
                   help="where the workbench's FMUs are built (default: $WORKBENCH_FMU_DIR; in a source "
                        "checkout its fmus/, else ~/.cache/workbench-3prs/fmus)")
    p.add_argument("--progress", choices=("auto", "on", "off"), default="auto", help="progress bar")
    p.add_argument("--timeout", type=timeout_option, default=None, metavar="SECONDS",
                   help="wall-clock limit per run: a run past it (a hung FMU) fails, naming the FMU, and the others go on")
    p.add_argument("--in-process", action="store_true",
                   help="run each run in its worker process, not in a child of it: a little faster, but an FMU "
                        "that crashes takes its worker down")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: write the report from the results already in the output folder")


def add_subcommand(subparsers) -> None:
    """Add ``batch``."""
    p = subparsers.add_parser("batch", help="run a matrix of scenarios in parallel and write a report",
                              description="Run every run of a matrix file (local processes or a Dask cluster), "
                                          "then write DIR/index.html and DIR/summary.csv.")
    p.add_argument("matrix", help="matrix TOML file")
    p.add_argument("-o", "--output", default=None, help="output folder (default: runs/<matrix name>)")
    add_run_options(p)
    p.set_defaults(func=batch_main)


def parse_only(items: list[str]) -> dict[str, list[str]]:
    """``--only AXIS=V1,V2`` options as axis -> value names."""
    from workbench.errors import ScenarioError

    out: dict[str, list[str]] = {}
    for item in items:
        axis, sep, values = item.partition("=")
        if not sep or not axis or not values:
            raise ScenarioError(f"--only {item}: AXIS=VALUE[,VALUE...]")
        out.setdefault(axis.strip(), []).extend(v.strip() for v in values.split(","))
    return out


def _run(matrix: Path, args) -> int:
    from workbench.batch.execute import BatchOptions, run_matrix
    from workbench.batch.matrix import load_matrix
    from workbench.batch.batch_report import write_batch_report

    from workbench.batch.execute import BatchInterrupted
    from workbench.output_dirs import folder_name, safe_text

    out = Path(args.output) if args.output else Path("runs") / folder_name(load_matrix(matrix).name)
    opts = BatchOptions(workers=args.workers, scheduler=args.scheduler,
                        fmu_dir=Path(args.fmu_dir) if args.fmu_dir else None, force=args.force,
                        progress=args.progress, timeout=args.timeout, isolate=not args.in_process)
    if args.report_only:
        from workbench.batch.execute import collect_batch

        result = collect_batch(matrix, out, only=parse_only(args.only))
    else:
        try:
            result = run_matrix(matrix, out, opts, only=parse_only(args.only))
        except BatchInterrupted as stop:  # Ctrl-C, SIGTERM, SIGHUP: the report of what was done, then stop
            import workbench.termination as termination

            result = stop.result
            index = _report(result, write_batch_report)
            kept = sum(not o.error.startswith("not run") for o in result.outcomes)
            print(f"workbench batch: interrupted ({termination.describe()}); {kept} of {len(result.outcomes)} runs "
                  f"have results (the interrupted ones up to where they stopped); report: {index}", file=sys.stderr)
            return termination.exit_status()
    index = _report(result, write_batch_report)
    n = len(result.outcomes)
    print(f"{result.matrix.name}: {n - result.n_failed} of {n} runs ok, {result.n_failed} failed, "
          f"{result.n_skipped} reused; {result.wall_time_s:.1f} s")
    for o in result.outcomes:
        if o.status not in ("ok", "terminated"):
            print(f"  failed: {o.run_id}: {safe_text(o.error)}", file=sys.stderr)
        elif o.warnings:
            print(f"  warning: {o.run_id}: {safe_text(o.warnings)}", file=sys.stderr)
    print(f"report: {index}")
    print(f"summary: {index.parent / 'summary.csv'}")
    return 1 if result.n_failed else 0


def _report(result, write_report):
    """Write the batch's report; a file system that fails under it is one line saying what is complete."""
    from workbench.output_dirs import OutputError, describe_os_error

    try:
        return write_report(result)
    except OSError as exc:
        def ids(runs) -> str:
            names = [o.run_id for o in runs]
            return (", ".join(names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")) or "none"

        done = [o for o in result.outcomes if o.status in ("ok", "terminated")]
        cut = [o for o in result.outcomes if o not in done and "failed (" in o.error and "writing" in o.error]
        raise OutputError(f"{result.out_dir}: writing the report failed ({describe_os_error(exc)}); runs with "
                          f"complete results in runs/: {ids(done)}; runs whose results a failed write cut: "
                          f"{ids(cut)}; summary.csv and index.html are incomplete") from None


def batch_main(args) -> int:
    """``workbench batch``."""
    from workbench.robot.prototype import data_path

    return _run(data_path(args.matrix), args)
