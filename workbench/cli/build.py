"""The ``workbench build`` subcommand: build the workbench's own FMUs (only those whose sources changed).

``workbench build [-o DIR] [--force] [NAME ...]`` calls
:func:`workbench.fmu.builder.build_fmu` for each name (default: every
registered FMU, :func:`workbench.fmu.builder.build_all`), prints one line per
FMU built or up to date, and one error line per FMU that failed. Without
names it builds the native FMUs too when a C compiler is there
(:func:`workbench.fmu.native_signals.build_native_all`: the sensor and the
trajectory of every committed trajectory file; the native controllers are
generated per model when a run asks for them), and says once when there is
none. Exit status: 0 when all built, 2 otherwise.
"""

from __future__ import annotations

import sys
from pathlib import Path

from workbench.errors import FMUError

__all__ = ["add_subcommand", "build_main"]


def add_subcommand(subparsers) -> None:
    """Add ``workbench build [-o DIR] [--force] [NAME ...]``."""
    from workbench.fmu.builder import registry_names

    p = subparsers.add_parser("build", help="build every FMU the workbench ships",
                              description="Build the workbench's own FMUs (only those whose sources changed).")
    p.add_argument("names", nargs="*", metavar="NAME",
                   help=f"FMUs to build (default: all of {', '.join(registry_names())})")
    p.add_argument("-o", "--output", default=None, help="output folder (default: $WORKBENCH_FMU_DIR; in a source checkout "
                                                              "its fmus/, else ~/.cache/workbench-3prs/fmus)")
    p.add_argument("--force", action="store_true", help="rebuild even when up to date")
    p.set_defaults(func=build_main)


def build_main(args) -> int:
    """Build the FMUs ``args`` names; print each outcome; return the exit status."""
    from workbench.fmu.builder import build_all, build_fmu

    if args.output:  # checked before the builds (each FMU has its own lock there)
        from workbench.output_dirs import claim_output_dir

        claim_output_dir(args.output, "FMU folder", lock=False)
    if args.names:
        results: dict[str, Path | FMUError] = {}
        for n in args.names:
            try:
                results[n] = build_fmu(n, args.output, args.force)
            except FMUError as exc:
                results[n] = exc
    else:
        from workbench.fmu.native_signals import build_native_all, native_available

        results = build_all(args.output, args.force)
        results.update(build_native_all())
        if not native_available():
            print("workbench build: no C compiler ($CC, else cc): the native FMUs are not built; the Python FMUs run",
                  file=sys.stderr)
    failed = 0
    for name, res in results.items():
        if isinstance(res, FMUError):
            failed += 1
            print(f"workbench build: error: {res}", file=sys.stderr)
        else:
            print(f"{name}: {res}")
    return 2 if failed else 0
