"""The ``workbench validate FMU`` subcommand: what fmpy and the workbench find wrong in an FMU.

Calls :func:`workbench.fmu.validation.validate` and prints one line per
problem (``-v``: also the notes, what was checked). Exit status: 0 when there
is no problem (notes do not count), 1 otherwise.
"""

from __future__ import annotations

__all__ = ["add_subcommand", "validate_main"]


def add_subcommand(subparsers) -> None:
    """Add ``workbench validate FMU``."""
    p = subparsers.add_parser("validate", help="what fmpy and the workbench find wrong in an FMU",
                              description="Validate an FMU: fmpy's checks, units, start values, "
                                          "initial values of outputs, and one step with default parameters.")
    p.add_argument("fmu", help="the .fmu file")
    p.add_argument("--no-run", action="store_true", help="only check the model description")
    p.add_argument("-v", "--verbose", action="store_true", help="also print what was checked")
    p.set_defaults(func=validate_main)


def validate_main(args) -> int:
    """Validate the FMU of ``args``; print the problems (and notes); return the exit status."""
    from workbench.fmu.validation import validate

    report = validate(args.fmu, run=not args.no_run)
    if args.verbose:
        for n in report.notes:
            print(f"note: {n}")
    for line in report.problems:
        print(f"{report.path.name}: {line}")
    if report.ok:
        hint = "" if args.verbose else " (-v shows what was checked and the notes)"
        print(f"{report.path.name}: no problems found{hint}")
        return 0
    return 1
