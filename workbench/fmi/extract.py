"""Where FMUs are extracted: :func:`extraction_dir`, a temporary folder per run that a killed run does not leak.

Every temporary folder of the workbench names its process (:func:`temp_prefix`:
``wb_<kind>_<pid>_...``), so that :func:`remove_dead_folders`, which every
command calls first, removes what a process killed with SIGKILL left behind.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

__all__ = ["extraction_dir", "process_alive", "temp_prefix", "remove_dead_folders"]

_DEAD = re.compile(r"^\.?wb[_-]([A-Za-z-]+)_(\d+)_")


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (a dead process not yet reaped)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rpartition(")")[2].split()[0] != "Z"
    except OSError:
        return True


def temp_prefix(kind: str) -> str:
    """The prefix of a temporary folder of this process: ``wb_<kind>_<pid>_``."""
    return f"wb_{kind}_{os.getpid()}_"


def remove_dead_folders(root: str | os.PathLike | None = None) -> list[str]:
    """Remove the workbench's temporary folders in ``root`` (default: the temporary folder) whose process is dead.

    Returns the names removed. A folder of a process that is alive, or that
    does not name a process, is left alone.
    """
    base = Path(root) if root is not None else Path(tempfile.gettempdir())
    removed = []
    try:
        entries = list(os.scandir(base))
    except OSError:
        return removed
    for e in entries:
        m = _DEAD.match(e.name)
        if m is None or int(m.group(2)) == os.getpid():
            continue
        try:
            if not e.is_dir(follow_symlinks=False):
                continue
        except OSError:
            continue
        if not process_alive(int(m.group(2))):
            shutil.rmtree(e.path, ignore_errors=True)
            removed.append(e.name)
    return removed


def extraction_dir() -> str:
    """A new temporary folder for a run's extracted FMUs, ``wb_cosim_<pid>_*``.

    Folders of processes that no longer exist (a run killed with SIGKILL cannot
    remove its own) are removed first, so the temporary folder holds at most
    the folders of the runs alive.
    """
    remove_dead_folders()
    return tempfile.mkdtemp(prefix=temp_prefix("cosim"))
