"""FMU code in a forked child process: a crash, an ``exit()`` or a hang inside it does not end the caller.

:func:`call_isolated` calls a function in a child and returns what it
returned, or how the child died (:class:`IsolatedCall`). The pieces it is
made of (:func:`send` and :func:`messages` for the pipe, :func:`stop_child`,
:func:`describe_death`, :func:`die_with_parent`) also serve the master's
isolated runs (:mod:`workbench.cosim.isolate`).

POSIX only (``os.fork``); elsewhere the call is direct.
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import struct
import sys
import time as _time
from dataclasses import dataclass
from typing import Any

__all__ = ["GRACE_S", "isolation_available", "die_with_parent", "send", "messages", "IsolatedCall", "call_isolated",
           "describe_death", "stop_child"]

#: Seconds a stopped child has to end by itself before it is killed.
GRACE_S = 1.0


def isolation_available() -> bool:
    """Whether runs can be isolated in a child process here (POSIX ``fork``)."""
    return hasattr(os, "fork")


def die_with_parent() -> None:
    """Ask the kernel to kill this process when its parent dies (Linux ``PR_SET_PDEATHSIG``); a no-op elsewhere."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - no prctl
        pass


def send(fd: int, obj: Any) -> None:
    """Write ``obj`` to the pipe ``fd``, pickled, after its length."""
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    data = struct.pack("<Q", len(data)) + data
    while data:
        n = os.write(fd, data)
        data = data[n:]


def messages(buf: bytes) -> list:
    """The objects :func:`send` wrote into ``buf`` (a last, incomplete one is left out)."""
    out = []
    while len(buf) >= 8:
        (n,) = struct.unpack("<Q", buf[:8])
        if len(buf) < 8 + n:
            break
        out.append(pickle.loads(buf[8:8 + n]))
        buf = buf[8 + n:]
    return out


@dataclass(frozen=True)
class IsolatedCall:
    """Outcome of :func:`call_isolated`.

    Attributes
    ----------
    value : object
        What the function returned (None when it did not return).
    notes : tuple
        What it reported through its ``note`` argument before it returned or died.
    death : str or None
        How the child ended when it did not return: a crash, an ``exit()``, or the timeout.
    """

    value: Any
    notes: tuple
    death: str | None


def call_isolated(fn, *args, timeout: float = 60.0) -> IsolatedCall:
    """Call ``fn(note, *args)`` in a forked child: a crash or ``exit()`` inside it does not end this process.

    ``note(obj)`` sends a picklable object to the parent as it goes (a stage
    reached, say), so that the parent knows how far the child got. The result
    must be picklable. On a platform without ``fork`` the call is direct.
    """
    if not isolation_available():
        notes: list = []
        return IsolatedCall(fn(notes.append, *args), tuple(notes), None)
    r, w = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        os.close(r)
        code = 0
        try:
            die_with_parent()
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            value = fn(lambda obj: send(w, ("note", obj)), *args)
            send(w, ("value", value))
        except BaseException as exc:
            try:
                send(w, ("error", f"{type(exc).__name__}: {exc}"))
            except OSError:
                pass
            code = 70
        finally:
            os._exit(code)
    os.close(w)
    buf = b""
    deadline = _time.monotonic() + timeout
    status = None
    try:
        while True:
            ready, _, _ = select.select([r], [], [], max(0.0, min(0.1, deadline - _time.monotonic())))
            if ready:
                chunk = os.read(r, 1 << 16)
                if not chunk:
                    break
                buf += chunk
            if _time.monotonic() >= deadline:
                status = stop_child(pid)
                break
        if status is None:
            status = os.waitpid(pid, 0)[1]
    except KeyboardInterrupt:
        stop_child(pid)
        raise
    finally:
        os.close(r)
    msgs = messages(buf)
    notes = tuple(obj for kind, obj in msgs if kind == "note")
    for kind, obj in msgs:
        if kind == "value":
            return IsolatedCall(obj, notes, None)
        if kind == "error":
            return IsolatedCall(None, notes, f"it raised {obj}")
    if _time.monotonic() >= deadline:
        return IsolatedCall(None, notes, f"no answer within {timeout:g} s (wall clock)")
    return IsolatedCall(None, notes, describe_death(status))


def describe_death(status: int) -> str:
    """How a child ended, in words, from its wait status."""
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        try:
            name = signal.Signals(sig).name
        except ValueError:
            name = f"signal {sig}"
        what = {"SIGSEGV": "segmentation fault", "SIGBUS": "bus error", "SIGFPE": "arithmetic fault",
                "SIGILL": "illegal instruction", "SIGABRT": "abort()", "SIGKILL": "killed"}.get(name, "")
        return f"the process crashed ({name}{': ' + what if what else ''})"
    if os.WIFEXITED(status):
        return f"the process ended with exit({os.WEXITSTATUS(status)})"
    return f"the process ended (status {status})"


def stop_child(pid: int) -> int:
    """SIGTERM, then SIGKILL after :data:`GRACE_S`; return the wait status."""
    try:
        os.kill(pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    deadline = _time.monotonic() + GRACE_S
    try:
        while _time.monotonic() < deadline:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                return status
            _time.sleep(0.01)
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        return os.waitpid(pid, 0)[1]
    except ChildProcessError:  # reaped already
        return 0
