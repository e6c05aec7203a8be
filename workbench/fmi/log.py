"""What FMUs log: one-line messages kept per instance, and the FMI 2 logger callback that collects them.

FMI 2 instances share one callback structure: fmpy's native logger proxy
formats the variadic message and calls one Python callback, which files the
message under the instance's name (:data:`HUB`). FMI 3 instances log through
a per-instance callback (:mod:`workbench.fmi.fmi3`) into the same kind of
queue.
"""

from __future__ import annotations

import ctypes
from collections import deque

__all__ = ["MAX_MESSAGES", "one_line", "LogHub", "HUB", "logged_warnings"]

#: How many log messages each instance keeps (the latest ones).
MAX_MESSAGES = 50


def one_line(exc: BaseException | str) -> str:
    """The text of ``exc`` on one line (its non-empty lines joined by `` | ``)."""
    return " | ".join(line.strip() for line in str(exc).splitlines() if line.strip())


class LogHub:
    """Collects FMI 2 log messages of every instance, keyed by instance name.

    Attributes
    ----------
    queues : dict of str to deque
        ``(status, one-line message)`` pairs of each instance, the latest :data:`MAX_MESSAGES`.
    categories : dict of str to set of str
        The log categories each instance used.
    """

    def __init__(self) -> None:
        self.queues: dict[str, deque] = {}
        self.categories: dict[str, set[str]] = {}
        self.callbacks = None

    def queue(self, name: str) -> deque:
        """The (emptied) message queue of instance ``name``."""
        q = self.queues.setdefault(name, deque(maxlen=MAX_MESSAGES))
        q.clear()
        return q

    def category_set(self, name: str) -> set[str]:
        """The (emptied) set of log categories of instance ``name``."""
        s = self.categories.setdefault(name, set())
        s.clear()
        return s

    def fmi2_callbacks(self):
        """The ``fmi2CallbackFunctions`` every FMI 2 instance is given (made once)."""
        if self.callbacks is None:
            from fmpy import calloc, free
            from fmpy.fmi2 import (
                fmi2CallbackAllocateMemoryTYPE,
                fmi2CallbackFreeMemoryTYPE,
                fmi2CallbackFunctions,
                fmi2CallbackLoggerTYPE,
            )
            from fmpy.logging import addLoggerProxy

            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self.log2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(ctypes.byref(cb))
            self.callbacks = cb
        return self.callbacks

    def log2(self, env, instance_name, status, category, message) -> None:
        """The FMI 2 logger: file one (already formatted) message under its instance."""
        name = instance_name.decode("utf-8", "replace") if instance_name else "?"
        text = message.decode("utf-8", "replace") if message else ""
        self.queues.setdefault(name, deque(maxlen=MAX_MESSAGES)).append((int(status), one_line(text)))
        self.categories.setdefault(name, set()).add(category.decode("utf-8", "replace") if category else "")


#: The one hub of this process.
HUB = LogHub()


def logged_warnings(instances, limit: int = 3) -> list[str]:
    """One line per instance that logged at warning level (an FMU saying it clamped a value, say).

    ``instances`` maps names to objects with ``messages``, ``(status, message)`` pairs
    (status 1 is a warning); the first ``limit`` distinct messages are quoted.
    """
    out = []
    for name, inst in instances.items():
        msgs = [m for st, m in getattr(inst, "messages", ()) if st == 1]
        if msgs:
            shown = list(dict.fromkeys(msgs))
            more = f" (and {len(shown) - limit} more)" if len(shown) > limit else ""
            out.append(f"FMU '{name}' logged {len(msgs)} warning(s): {' | '.join(shown[:limit])}{more}")
    return out
