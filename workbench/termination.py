"""Termination signals handled as Ctrl-C: SIGTERM and SIGHUP stop a command the way SIGINT does.

A job scheduler, systemd or a container runtime stops a job with SIGTERM; a
closed terminal sends SIGHUP. :func:`install` makes both (and SIGINT) raise
:class:`KeyboardInterrupt` in the main thread, as Python does for SIGINT, so
that every path that keeps its results on Ctrl-C keeps them on these too;
:func:`received` says which signal it was, :func:`describe` names it for a
message and :func:`exit_status` is ``128 + signal`` (130 for SIGINT, 143 for
SIGTERM, 129 for SIGHUP).

:func:`install_stop_request` is the variant for worker processes: the signal
only sets a flag that the worker's loop reads (``request_stop``).
"""

from __future__ import annotations

import signal
from typing import Any, Callable

__all__ = ["TERMINATION_SIGNALS", "install", "restore", "received", "describe", "exit_status", "install_stop_request",
           "reset"]

#: The signals that end a command as Ctrl-C does.
TERMINATION_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

_STATE: dict[str, Any] = {"signal": None}


def _handler(signum: int, frame: Any) -> None:
    if _STATE["signal"] is None:
        _STATE["signal"] = signum
    raise KeyboardInterrupt


def install() -> dict:
    """Make SIGINT, SIGTERM and SIGHUP raise KeyboardInterrupt in this process (main thread only).

    Returns the handlers replaced, for :func:`restore` (a program that calls the command line in-process
    gets its own back).
    """
    import threading

    previous: dict = {}
    if threading.current_thread() is not threading.main_thread():
        return previous
    for s in TERMINATION_SIGNALS:
        try:
            if signal.getsignal(s) == signal.SIG_IGN:
                continue  # ignored by whoever started us (nohup; a shell's background job and SIGINT), as Python does
            previous[s] = signal.signal(s, _handler)
        except (OSError, ValueError):  # pragma: no cover - not settable here
            pass
    return previous


def restore(previous: dict) -> None:
    """Put back the handlers :func:`install` replaced."""
    for s, h in previous.items():
        try:
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        except (OSError, ValueError, TypeError):  # pragma: no cover
            pass


def install_stop_request(request_stop: Callable[[int, Any], None]) -> None:
    """In a worker process: SIGINT, SIGTERM and SIGHUP call ``request_stop`` (which sets a flag) and are remembered."""

    def handler(signum: int, frame: Any) -> None:
        if _STATE["signal"] is None:
            _STATE["signal"] = signum
        request_stop(signum, frame)

    for s in TERMINATION_SIGNALS:
        try:
            signal.signal(s, handler)
        except (OSError, ValueError):  # pragma: no cover
            pass


def received() -> int | None:
    """The first termination signal this process received since :func:`install`, or None (a plain KeyboardInterrupt)."""
    return _STATE["signal"]


def reset() -> None:
    """Forget a received signal (for a process that goes on, such as a test calling the command line twice)."""
    _STATE["signal"] = None


def describe(signum: int | None = None) -> str:
    """``"Ctrl-C (SIGINT)"``, ``"SIGTERM"`` or ``"SIGHUP"``: what stopped the command."""
    s = received() if signum is None else signum
    if s is None or s == signal.SIGINT:
        return "Ctrl-C"
    try:
        return signal.Signals(s).name
    except ValueError:  # pragma: no cover
        return f"signal {s}"


def exit_status(signum: int | None = None) -> int:
    """``128 + signal`` of what stopped the command (130 when it was Ctrl-C or unknown)."""
    s = received() if signum is None else signum
    return 128 + int(s if s is not None else signal.SIGINT)
