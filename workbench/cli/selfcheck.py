"""The ``workbench selfcheck`` subcommand: the robot model's consistency checks, as numbers.

``workbench selfcheck [--prototype N ...] [--poses N]`` prints
:func:`workbench.robot.consistency.run_selfcheck` for each prototype (default:
the paper's three) and how long it took.
"""

from __future__ import annotations

import time

__all__ = ["add_subcommand", "selfcheck_main"]

#: The prototypes checked when ``--prototype`` is not given.
DEFAULT_PROTOTYPES = ("1", "2", "3")


def add_subcommand(subparsers) -> None:
    """Add ``workbench selfcheck`` to the command line."""
    p = subparsers.add_parser("selfcheck", help="print the robot model's self-check for a prototype")
    p.add_argument("--prototype", "-p", action="append", default=None,
                   help="1, 2, 3 or a prototype file (repeatable; default: all three)")
    p.add_argument("--poses", type=_poses, default=300, help="number of random poses (default 300, at least 1)")
    p.set_defaults(func=selfcheck_main)


def _poses(text: str) -> int:
    """``--poses``: a whole number >= 1 (at most 10^7: the check keeps every pose in memory)."""
    import argparse

    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a whole number of poses >= 1, got {text!r}") from None
    if not 1 <= n <= 10**7:
        raise argparse.ArgumentTypeError(f"a number of poses from 1 to 10000000, got {n}")
    return n


def selfcheck_main(args) -> int:
    """Print the self-check of each prototype of ``args``; return 0."""
    from workbench.robot import load_prototype
    from workbench.robot.consistency import run_selfcheck

    for spec in args.prototype or DEFAULT_PROTOTYPES:
        proto = load_prototype(spec)
        t0 = time.perf_counter()
        report = run_selfcheck(proto, n_poses=args.poses)
        print(f"robot model self-check: {proto.name} ({proto.source})")
        for line in report.lines()[1:]:
            print("  " + line)
        print(f"  {'elapsed_s':24s} {time.perf_counter() - t0:24.3f}")
    return 0
