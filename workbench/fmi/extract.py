"""Where FMUs are extracted: :func:`extraction_dir`, a temporary folder per run that a killed run does not leak.

Every temporary folder of the workbench names its process (:func:`temp_prefix`:
``wb_<kind>_<pid>_...``), so that :func:`remove_dead_folders`, which every
command calls first, removes what a process killed with SIGKILL left behind.
A run's folder also names the process group of its FMUs' child process
(:func:`name_group`): when the folder's process is dead, what is left of that
group (processes an FMU started) is killed before the folder is removed.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

__all__ = ["extraction_dir", "process_alive", "temp_prefix", "remove_dead_folders", "name_group", "GROUP_FILE"]

#: The file in a run's temporary folder that names its process group.
GROUP_FILE = "group"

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
            _end_dead_group(Path(e.path) / GROUP_FILE)
            shutil.rmtree(e.path, ignore_errors=True)
            removed.append(e.name)
    return removed


def name_group(folder: str | os.PathLike, pgid: int) -> None:
    """Write into a run's temporary ``folder`` the process group ``pgid`` its FMUs run in."""
    try:
        (Path(folder) / GROUP_FILE).write_text(f"{int(pgid)}\n")
    except OSError:  # pragma: no cover - the guard still ends the group
        pass


def _end_dead_group(file: Path) -> None:
    """Kill the process group a dead run's folder names, if its leader (the run's child) is dead too.

    A group whose leader is dead cannot be another's: a process group's id is
    its leader's process id, which is not reused while the group has members.
    """
    import signal

    try:
        pgid = int(file.read_text().strip())
    except (OSError, ValueError):
        return
    if pgid <= 1 or pgid == os.getpgrp() or process_alive(pgid):
        return
    try:
        os.killpg(pgid, signal.SIGKILL)
    except OSError:  # gone already, or not ours
        pass


def extraction_dir() -> str:
    """A new temporary folder for a run's extracted FMUs, ``wb_cosim_<pid>_*``.

    Folders of processes that no longer exist (a run killed with SIGKILL cannot
    remove its own) are removed first, so the temporary folder holds at most
    the folders of the runs alive.
    """
    remove_dead_folders()
    return tempfile.mkdtemp(prefix=temp_prefix("cosim"))
