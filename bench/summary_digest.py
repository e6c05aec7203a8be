"""The digest of a study's or batch's summary.csv without its wall-clock columns.

Run ``python bench/summary_digest.py RUN_DIR/summary.csv [OTHER/summary.csv]``.

``wall_time_s`` and ``real_time_factor`` differ between any two runs of the
same matrix; every other column (the errors to 17 significant digits, the
statuses, the identification's seeds and sizes) is the same on every run
with the same seeds. The digest is the SHA-256 of the file with those two
columns removed, so "behaviour unchanged" across a change of the code is one
line to compare. With two files, it also names the first differing cell of
the runs they share and exits 1 when any differs. Figures only.
"""

from __future__ import annotations

import csv
import hashlib
import sys
from pathlib import Path

__all__ = ["WALL_CLOCK_COLUMNS", "deterministic_rows", "summary_digest", "main"]

WALL_CLOCK_COLUMNS = ("wall_time_s", "real_time_factor")


def deterministic_rows(path: str | Path) -> list[dict[str, str]]:
    """The rows of ``path`` as dictionaries, without the wall-clock columns."""
    with open(path, newline="") as f:
        return [{k: v for k, v in row.items() if k not in WALL_CLOCK_COLUMNS} for row in csv.DictReader(f)]


def summary_digest(path: str | Path) -> str:
    """SHA-256 of ``path``'s header and rows in file order, wall-clock columns removed."""
    rows = deterministic_rows(path)
    h = hashlib.sha256()
    if rows:
        h.update((",".join(rows[0]) + "\n").encode())
    for row in rows:
        h.update((",".join(row.values()) + "\n").encode())
    return h.hexdigest()


def main(argv: list[str] | None = None) -> int:
    """Print the digest of each file; with two, compare the runs they share."""
    args = sys.argv[1:] if argv is None else argv
    if not 1 <= len(args) <= 2:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    for a in args:
        print(f"{summary_digest(a)}  {a}  ({len(deterministic_rows(a))} runs)")
    if len(args) == 1:
        return 0
    first, second = ({r["run_id"]: r for r in deterministic_rows(a)} for a in args)
    shared = [k for k in first if k in second]
    for k in shared:
        for col, v in first[k].items():
            if second[k].get(col) != v:
                print(f"differs: run {k}, column {col}: {v!r} against {second[k].get(col)!r}")
                return 1
    print(f"{len(shared)} shared runs identical in every column but {', '.join(WALL_CLOCK_COLUMNS)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
