"""Writing a command's outputs safely: the output folder checked and locked before the work, safe folder names.

Every command that writes checks its output location before it runs
(:func:`claim_output_dir` for a folder, :func:`check_output_file` for one
file such as an exported ``.fmu`` or ``.ssp``), so that a finished run is not
lost to a folder that turns out to be unusable:

* the path exists and is a folder, or can be made (no file in the way, no
  file among its parents);
* it is writable (a probe file is created and removed: a read-only mount is
  found here, whatever the permission bits say);
* there is room for what the command will write, where that is known.

One output folder has one writer: :func:`claim_output_dir` takes an
exclusive ``fcntl.flock`` on ``DIR/.workbench.lock`` and keeps it until the
process ends. The kernel releases such a lock when its holder dies, even
after ``kill -9``, so a dead process never holds a folder.

A write that fails on the way (``ENOSPC``, ``EIO``) is reported by
:class:`OutputWriter`: one :class:`OutputError` line naming the folder, the
reason, the files that are complete and the one that is not.

:func:`folder_name` turns a label (a scenario's, an SSD's or a run's name)
into one safe folder name of at most :data:`MAX_FOLDER_BYTES` bytes, with a
hash suffix where the label had to be changed or cut.
"""

from __future__ import annotations

import errno
import hashlib
import os
import shutil
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path

from workbench.errors import WorkbenchError

__all__ = ["LOCK_NAME", "MAX_FOLDER_BYTES", "OutputError", "folder_name", "claim_output_dir", "release_output_dir",
           "check_output_file", "check_room", "OutputWriter", "describe_os_error", "safe_text"]

#: The lock file of an output folder.
LOCK_NAME = ".workbench.lock"

#: Longest folder name the workbench derives from a label, bytes of UTF-8 (file systems allow 255).
MAX_FOLDER_BYTES = 100

#: Bytes kept free beyond an estimate (summary, plots, the report).
_MARGIN_BYTES = 1 << 20


class OutputError(WorkbenchError):
    """An output location cannot be used, or a write to it failed."""


# -- names ------------------------------------------------------------------------------------------------

def _safe_char(c: str) -> bool:
    if c in "._+-=,@":
        return True
    return unicodedata.category(c)[0] in "LN"


def folder_name(label: str, limit: int = MAX_FOLDER_BYTES) -> str:
    """One safe folder name for ``label``: unchanged when it is already safe and short.

    Characters other than letters, digits and ``. _ + - = , @`` become ``_``
    (so ``/``, ``..``, control and format characters, line separators and
    spaces never reach a path); a name that had to be changed, starts with a
    dot, or is longer than ``limit`` bytes of UTF-8 is cut and given a suffix
    of the label's hash, so that two labels do not share a folder.
    """
    text = unicodedata.normalize("NFC", str(label))
    safe = "".join(c if _safe_char(c) else "_" for c in text)
    changed = safe != str(label) or safe.startswith(".") or not safe.strip("_")
    if not changed and len(safe.encode()) <= limit:
        return safe
    digest = hashlib.sha256(str(label).encode("utf-8", "surrogatepass")).hexdigest()[:10]
    head = safe.lstrip(".")
    room = limit - len(digest) - 1
    cut = head.encode()[:room].decode("utf-8", "ignore").rstrip("_")
    return f"{cut}-{digest}" if cut else f"run-{digest}"


def safe_text(text: str) -> str:
    """``text`` with control, format and separator characters escaped (``\\x1b``, ``\\u200b``), for printing."""
    out = []
    for c in str(text):
        cat = unicodedata.category(c)
        if cat in ("Cc", "Cf", "Zl", "Zp", "Cs", "Co", "Cn") and c not in "\t":
            out.append(c.encode("unicode_escape").decode("ascii"))
        else:
            out.append(c)
    return "".join(out)


# -- errors ------------------------------------------------------------------------------------------------

def describe_os_error(exc: OSError) -> str:
    """An OS error in words: the reason, without the path (``No space left on device``)."""
    if exc.errno is not None:
        return os.strerror(exc.errno)
    return str(exc) or type(exc).__name__


# -- checks before the work --------------------------------------------------------------------------------

def _first_existing(path: Path) -> tuple[Path, list[Path]]:
    """The nearest existing ancestor of ``path`` (or ``path``), and the parts to be made below it."""
    missing = []
    p = path
    while True:
        try:
            os.lstat(p)
            return p, missing
        except FileNotFoundError:
            missing.append(p)
        except NotADirectoryError:
            missing.append(p)
        except OSError as exc:
            raise OutputError(f"{p}: an output location that can be read ({describe_os_error(exc)})") from None
        if p.parent == p:
            return p, missing
        p = p.parent


def _ensure_folder(path: Path, what: str) -> None:
    base, missing = _first_existing(path)
    if base.is_symlink() and not base.exists():
        raise OutputError(f"{base}: {what}: a folder, this is a broken symbolic link")
    if not missing:
        if not path.is_dir():
            kind = "a device" if path.exists() and not path.is_file() else "a file"
            raise OutputError(f"{path}: {what}: a folder, this is {kind}")
        return
    if not base.is_dir():
        raise OutputError(f"{path}: {what}: a folder that can be made, {base} is a file")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{path}: {what}: a folder that can be made ({describe_os_error(exc)})") from None


def _probe(folder: Path, what: str) -> None:
    probe = folder / f".workbench-probe-{os.getpid()}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.write(fd, b"x")
        finally:
            os.close(fd)
    except OSError as exc:
        raise OutputError(f"{folder}: {what}: a writable folder ({describe_os_error(exc)})") from None
    finally:
        try:
            os.unlink(probe)
        except OSError:
            pass


def check_room(folder: str | os.PathLike, need_bytes: int, what: str = "output folder") -> None:
    """Refuse when the file system of ``folder`` has less than ``need_bytes`` (plus 1 MiB) free."""
    if need_bytes <= 0:
        return
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return
    if free < need_bytes + _MARGIN_BYTES:
        raise OutputError(f"{folder}: {what}: room for about {_mib(need_bytes + _MARGIN_BYTES)}, "
                          f"the file system has {_mib(free)} free")


def _mib(n: int) -> str:
    return f"{n / 2**20:.3g} MiB"


@dataclass
class _Held:
    fd: int
    path: Path


_HELD: dict[str, _Held] = {}


def _lock(folder: Path, what: str) -> None:
    import fcntl

    key = str(folder.resolve())
    if key in _HELD:  # this process holds it already (a study's batch inside its own folder)
        return
    lock = folder / LOCK_NAME
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        raise OutputError(f"{folder}: {what}: a writable folder ({describe_os_error(exc)})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        try:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip()
        except OSError:
            holder = ""
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            who = f" ({holder})" if holder else ""
            raise OutputError(f"{folder}: {what}: a folder no other command is writing, another workbench command "
                              f"is writing it{who}; wait for it or choose another output folder") from None
        raise OutputError(f"{folder}: {what}: a folder that can be locked ({describe_os_error(exc)})") from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}\n".encode(), 0)
    except OSError:
        pass
    _HELD[key] = _Held(fd, folder)


def claim_output_dir(path: str | os.PathLike, what: str = "output folder", need_bytes: int = 0,
                     lock: bool = True) -> Path:
    """Check an output folder before the work and take it for this process; return it.

    The folder is made when missing; it must be writable and have room for
    ``need_bytes`` (when known, else 0). The lock (``DIR/.workbench.lock``,
    ``flock``) is held until :func:`release_output_dir` or the end of the
    process; a second claim of the same folder by this process is a no-op.

    Raises
    ------
    OutputError
        One line naming the path: a file in the way, a file among its parents,
        not writable (a read-only mount), no room, or in use by another command.
    """
    folder = Path(os.path.expanduser(os.fspath(path)))
    if "\0" in str(folder):
        raise OutputError(f"{str(folder)!r}: {what}: a path without NUL characters")
    _ensure_folder(folder, what)
    _probe(folder, what)
    if lock:  # False: a folder with locks of its own per file (the FMU builds'), checked only
        _lock(folder, what)
    check_room(folder, need_bytes, what)
    return folder


def release_output_dir(path: str | os.PathLike) -> None:
    """Give up this process's claim of a folder (the lock file stays; it means nothing without its lock)."""
    held = _HELD.pop(str(Path(path).resolve()), None)
    if held is not None:
        os.close(held.fd)


def check_output_file(path: str | os.PathLike, what: str = "output file", need_bytes: int = 0) -> Path:
    """Check, before the work, that a file can be written at ``path``; return it.

    Its folder must exist or be makeable, and be writable; ``path`` itself must
    not be a folder or a device (an existing regular file is replaced).
    """
    p = Path(os.path.expanduser(os.fspath(path)))
    if "\0" in str(p):
        raise OutputError(f"{str(p)!r}: {what}: a path without NUL characters")
    if p.is_dir():
        raise OutputError(f"{p}: {what}: a file name, this is a folder")
    if p.exists() and not p.is_file():
        raise OutputError(f"{p}: {what}: a regular file, this is a device or other special file")
    _ensure_folder(p.parent, f"folder of the {what}")
    _probe(p.parent, f"folder of the {what}")
    check_room(p.parent, need_bytes, f"folder of the {what}")
    return p


# -- writes that fail on the way ---------------------------------------------------------------------------

@dataclass
class OutputWriter:
    """Keeps track of the files a command has completed in ``folder``, so a failed write says what is kept.

    Use :meth:`write` for each file (``fn(path)`` writes it); an ``OSError``
    (no space, an I/O error, a read-only remount) becomes one
    :class:`OutputError` line naming the folder, the reason, the complete
    files and the file that is not.
    """

    folder: Path
    complete: list[str] = field(default_factory=list)

    def write(self, name: str, fn, note: str = "") -> object:
        """Write ``folder/name`` with ``fn(path)``; return what ``fn`` returned."""
        try:
            value = fn(self.folder / name)
        except OSError as exc:
            done = ", ".join(self.complete) if self.complete else "none"
            more = f" ({note})" if note else ""
            raise OutputError(f"{self.folder}: writing {name} failed ({describe_os_error(exc)}); "
                              f"complete: {done}; {name} is incomplete{more}") from None
        self.complete.append(name)
        return value
