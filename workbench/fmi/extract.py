"""Where FMUs are extracted: :func:`extraction_dir`, a temporary folder per run that a killed run does not leak."""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

__all__ = ["extraction_dir", "process_alive"]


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


def extraction_dir() -> str:
    """A new temporary folder for a run's extracted FMUs, ``wb_cosim_<pid>_*``.

    Folders of processes that no longer exist (a run killed with SIGKILL cannot
    remove its own) are removed first, so the temporary folder holds at most
    the folders of the runs alive.
    """
    root = Path(tempfile.gettempdir())
    try:
        entries = list(root.glob("wb_cosim_*"))
    except OSError:
        entries = []
    for e in entries:
        m = re.match(r"wb_cosim_(\d+)_", e.name)
        if m is None or int(m.group(1)) == os.getpid():
            continue
        if not process_alive(int(m.group(1))):
            shutil.rmtree(e, ignore_errors=True)
    return tempfile.mkdtemp(prefix=f"wb_cosim_{os.getpid()}_")
