"""FMU code in a forked child process: a crash, an ``exit()`` or a hang inside it does not end the caller.

:func:`call_isolated` calls a function in a child and returns what it
returned, or how the child died (:class:`IsolatedCall`). The pieces it is
made of (:func:`send` and :func:`messages` for the pipe, :func:`stop_child`,
:func:`describe_death`, :func:`die_with_parent`, :class:`GroupGuard`) also serve the master's
isolated runs (:mod:`workbench.cosim.isolate`).

A child runs as the leader of its own process group, so that the processes
its FMU starts are in that group. They end with it, however the caller ends:
the caller kills the group when the call is over, and a :class:`GroupGuard`
kills it when the caller dies without doing so (``kill -9`` of the workbench):
a small process that waits on a pipe only the caller holds, and kills the
group when that pipe closes without a word. The child itself dies with its
caller (Linux ``PR_SET_PDEATHSIG``; elsewhere the guard kills it with its group).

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
           "describe_death", "stop_child", "GroupGuard", "own_group", "end_group"]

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


def own_group() -> None:
    """In a forked child: lead a process group of its own (the processes an FMU starts are in it)."""
    try:
        os.setpgid(0, 0)
    except OSError:  # pragma: no cover - not permitted here
        pass


def end_group(pid: int) -> None:
    """Kill what is left of the process group that child ``pid`` leads (processes its FMU started and left)."""
    try:
        if os.getpgid(pid) != pid:
            return
    except ProcessLookupError:
        pass  # the child is gone; its group may live on in its descendants
    except OSError:  # pragma: no cover
        return
    try:
        os.killpg(pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


class GroupGuard:
    """A process that kills a child's process group if the caller dies before it has ended the group.

    Use: ``guard = GroupGuard()`` before ``os.fork()``; in the child, ``guard.drop()``
    (the child and what its FMU starts must not hold the pipe); in the caller,
    ``guard.watch(pid)`` after the fork and ``guard.release()`` once the group
    is ended. The guard leads a group of its own and ignores SIGINT, SIGTERM
    and SIGHUP (a terminal's or a scheduler's signal to the caller's group is
    the caller's to handle); it ends when the caller releases it or dies.
    Without ``fork`` it does nothing.
    """

    def __init__(self) -> None:
        self._r, self._w = os.pipe() if isolation_available() else (-1, -1)
        self.pid: int | None = None

    def drop(self) -> None:
        """In the forked child: close the guard's pipe."""
        for fd in (self._r, self._w):
            if fd >= 0:
                os.close(fd)
        self._r = self._w = -1

    def watch(self, pgid: int) -> None:
        """In the caller, after the fork: start the guard over the process group ``pgid``."""
        if self._r < 0:
            return
        try:
            os.setpgid(pgid, pgid)  # as the child does: the group exists before the guard may act on it
        except OSError:
            pass
        pid = os.fork()
        if pid == 0:  # pragma: no cover - the guard (covered through the kill -9 tests)
            try:
                os.setpgid(0, 0)
                for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
                    signal.signal(s, signal.SIG_IGN)
                r = self._r
                os.closerange(0, r)
                os.closerange(r + 1, 1 << 16)
                while True:
                    try:
                        word = os.read(r, 1)
                        break
                    except InterruptedError:
                        continue
                if not word:  # the caller died without releasing the guard
                    try:
                        os.killpg(pgid, signal.SIGKILL)
                    except OSError:
                        pass
            finally:
                os._exit(0)
        os.close(self._r)
        self._r = -1
        self.pid = pid

    def release(self) -> None:
        """In the caller, once the group is ended: let the guard go without killing anything."""
        if self._w >= 0:
            try:
                os.write(self._w, b"x")
            except OSError:  # pragma: no cover
                pass
            os.close(self._w)
            self._w = -1
        if self._r >= 0:
            os.close(self._r)
            self._r = -1
        if self.pid is not None:
            try:
                os.waitpid(self.pid, 0)
            except ChildProcessError:  # pragma: no cover
                pass
            self.pid = None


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
    guard = GroupGuard()
    r, w = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        os.close(r)
        guard.drop()
        code = 0
        try:
            die_with_parent()
            own_group()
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
    guard.watch(pid)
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
        end_group(pid)
        guard.release()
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
