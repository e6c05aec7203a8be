"""The first import of Exudyn, made safe for any calling thread (see :func:`load_exudyn`)."""

from __future__ import annotations

import importlib
import sys
import threading

__all__ = ["load_exudyn"]


def load_exudyn():
    """Import Exudyn, the first time on a short-lived Python thread, and return the module.

    Exudyn is a pybind11 extension. The first pybind11 extension imported in
    a process creates pybind11's shared "internals", and with them stores the
    importing thread's ``PyThreadState`` in a thread-specific slot of that OS
    thread (``get_internals``: ``PYBIND11_TLS_REPLACE_VALUE(internals->tstate,
    PyThreadState_Get())``). pybind11's ``gil_scoped_acquire`` later trusts that
    slot: Exudyn's solver acquires the GIL that way to call the plant's
    Python callback (the Jacobian policy) inside ``SolveSteps``. When the
    first import runs on a host's own C++ worker thread (libcosim calls FMUs
    that way), pythonfmu wraps each FMI call in ``PyGILState_Ensure`` /
    ``PyGILState_Release``, which creates a temporary thread state and deletes
    it when the call returns: the slot then points at freed memory, and the
    next ``SolveSteps`` on that OS thread crashes (exit 139) or deadlocks.
    Importing on a Python thread of our own, which ends right after, keeps
    the slot on a thread that no longer runs; every other thread finds its
    slot empty and pybind11 falls back to the calling thread's live state.

    Returns
    -------
    module
        The ``exudyn`` module.
    """
    module = sys.modules.get("exudyn")
    if module is not None:
        return module
    failure: list[BaseException] = []

    def load() -> None:
        try:
            importlib.import_module("exudyn")
        except BaseException as exc:  # re-raised in the caller's thread
            failure.append(exc)

    worker = threading.Thread(target=load, name="workbench-exudyn-import", daemon=True)
    worker.start()
    worker.join()
    if failure:
        raise failure[0]
    return sys.modules["exudyn"]
