"""The ``workbench`` command line: the top layer, one module per command, each calling public functions.

Each module listed in :data:`COMMAND_MODULES` exposes ``add_subcommand(subparsers)``
which adds its parser and sets ``func`` to a callable taking the parsed
arguments and returning an exit code; it turns the arguments into the typed
options of the function it calls (``workbench.cli.identify`` builds an
:class:`~workbench.experiments.job.IdentifyJob` for
:func:`~workbench.experiments.job.identify_prototype`, and so on). Those modules import nothing heavy at
import time, so ``workbench --help`` stays fast. No module below this
package reads the command line (none imports argparse).

A :class:`~workbench.errors.WorkbenchError` raised by a command is printed as one
line on stderr and the process exits with status 2; no traceback. So is an
``OSError`` that escapes a command (a file system that fails under it), naming
the path. SIGTERM and SIGHUP end a command as Ctrl-C does
(:mod:`workbench.termination`): what it had is kept and said, its temporary
folders are removed, and the exit status is 128 + the signal. Every command
first removes the temporary folders that dead workbench processes left
(:func:`workbench.fmi.extract.remove_dead_folders`: after a ``kill -9``).

``--native-kernels on`` (the default of the command line) switches on the native
kernels of :mod:`workbench.robot.kernels` for the command, its worker
processes and the workbench FMUs it runs in-process (``WORKBENCH_NATIVE=1``):
they compile the generated model code with the system's C compiler into a
cache. ``--native-kernels off`` keeps every control step in Python and runs no
compiler. The workbench as a library does not compile unless asked.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys

from workbench import __version__
from workbench.errors import WorkbenchError

__all__ = ["COMMAND_MODULES", "build_parser", "main"]

#: Modules that contribute subcommands, in the order ``--help`` lists them.
COMMAND_MODULES = [
    "workbench.cli.selfcheck",
    "workbench.cli.build",
    "workbench.cli.run",
    "workbench.cli.identify",
    "workbench.cli.export",
    "workbench.cli.validate",
    "workbench.cli.batch",
    "workbench.cli.study",
    "workbench.cli.robustness",
]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (the usage itself is in ``--help``)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every contributed subcommand."""
    parser = _Parser(
        prog="workbench",
        description="Virtual prototyping workbench for model-based control of the 3-PRS parallel robot.",
    )
    parser.add_argument("--version", action="version", version=f"workbench {__version__}")
    parser.add_argument("--native-kernels", choices=("on", "off"), default="on",
                        help="native kernels: compile the generated model code with the C compiler (on, the "
                             "default) or keep control steps in Python and run no compiler (off)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_subcommand(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line and return its exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    # the library reports through logging; the command line prints its warnings as one line each on stderr
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.WARNING, format="%(message)s", stream=sys.stderr)
    # explicit, for this command, its worker processes and the FMUs it runs (they read the environment)
    os.environ["WORKBENCH_NATIVE"] = "1" if args.native_kernels == "on" else "0"
    import workbench.termination as termination
    from workbench.fmi.extract import remove_dead_folders
    from workbench.output_dirs import describe_os_error, safe_text

    termination.reset()
    previous = termination.install()
    try:
        remove_dead_folders()
        return int(args.func(args) or 0)
    except WorkbenchError as exc:
        print(f"workbench {args.command}: error: {safe_text(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"workbench {args.command}: interrupted ({termination.describe()})", file=sys.stderr)
        return termination.exit_status()
    except OSError as exc:  # the file system failed under the command: one line naming the path
        where = exc.filename if exc.filename is not None else "(file system)"
        print(f"workbench {args.command}: error: {safe_text(where)}: {describe_os_error(exc)}", file=sys.stderr)
        return 2
    finally:
        termination.restore(previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
