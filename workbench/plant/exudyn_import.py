"""The first import of Exudyn: which of its two compiled modules, made safe for any calling thread.

Exudyn ships two builds of its solver: ``exudynCPP``, for the baseline
x86-64 instruction set and with range checks on every vector and matrix
access, and ``exudynCPPfast``, without those checks and compiled for AVX2.
The plant uses the fast one where the processor reports AVX2 (Exudyn falls
back to the checked one otherwise): the same model and the same algorithms,
about 10 % fewer instructions per plant step (``bench/instructions.py``,
Prototype 3: 626 k to 566 k). The two agree to rounding, not bit for bit
(vectorised sums are added in another order; over 300 PD-driven steps,
tests/test_rig.py: at most 1.1e-15 m in the sliders and 3.1e-13 m/s in
their rates, below the Newton tolerance of a step). The plant's model is
unchanged, and a range error, which the checked build would raise, is a
bug of the model, not of a user's input: the plant's inputs are checked in
Python before they reach the solver.

``WORKBENCH_EXUDYN=checked`` in the environment selects the checked build
(to look for such a bug, or to compare); ``fast`` (or nothing) the fast one.
Code that imports Exudyn itself before the plant does, or sets Exudyn's own
``sys.exudynFast`` or ``EXUDYN_MODULE``, keeps its choice; the process then
sets ``WORKBENCH_EXUDYN`` (where it is not set) to the module it runs, so that
its child processes (simulation workers, isolated FMUs) load the same one and
a run gives the same floats in every mode. :func:`exudyn_module` names the
module that was loaded.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import logging
import os
import sys
import threading
from types import ModuleType

__all__ = ["load_exudyn", "exudyn_module", "EXUDYN_CHOICE_VARIABLE", "EXUDYN_CHOICES"]

#: The environment variable that chooses Exudyn's compiled module for the plant.
EXUDYN_CHOICE_VARIABLE = "WORKBENCH_EXUDYN"
#: What it may say: ``"fast"`` (the default: exudynCPPfast where the processor has AVX2) or ``"checked"`` (exudynCPP).
EXUDYN_CHOICES = ("fast", "checked")


def _wants_fast() -> bool:
    """Whether this process asks Exudyn for its fast module (see the module's docstring)."""
    from workbench.errors import WorkbenchError

    choice = os.environ.get(EXUDYN_CHOICE_VARIABLE, "").strip().lower() or "fast"
    if choice not in EXUDYN_CHOICES:
        raise WorkbenchError(f"environment variable {EXUDYN_CHOICE_VARIABLE}={os.environ[EXUDYN_CHOICE_VARIABLE]!r}: "
                             f"expected one of {', '.join(EXUDYN_CHOICES)}")
    return choice == "fast"


def load_exudyn() -> ModuleType:
    """Import Exudyn, the first time on a short-lived Python thread, and return the module.

    The first time, the compiled module is chosen as the module's docstring
    says, and what Exudyn prints on importing it (a line saying the fast
    module has no range checks) goes to this module's logger at debug level
    instead of the caller's standard output, which may be an FMU host's.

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

    Raises
    ------
    WorkbenchError
        ``WORKBENCH_EXUDYN`` says something other than ``fast`` or ``checked``.
    """
    module = sys.modules.get("exudyn")
    if module is not None:
        _tell_children()
        return module
    if not hasattr(sys, "exudynFast") and not os.environ.get("EXUDYN_MODULE", "").strip():
        setattr(sys, "exudynFast", _wants_fast())  # Exudyn's own switch (sys.exudynFast), read on its import
    failure: list[BaseException] = []
    said = io.StringIO()

    def load() -> None:
        try:
            with contextlib.redirect_stdout(said):
                importlib.import_module("exudyn")
        except BaseException as exc:  # re-raised in the caller's thread
            failure.append(exc)

    worker = threading.Thread(target=load, name="workbench-exudyn-import", daemon=True)
    worker.start()
    worker.join()
    if said.getvalue().strip():
        logging.getLogger(__name__).debug("importing Exudyn: %s", said.getvalue().strip())
    if failure:
        raise failure[0]
    _tell_children()
    return sys.modules["exudyn"]


def _tell_children() -> None:
    """Let this process's child processes load the module it loaded (unless the environment already says).

    A plant in this process and plants in its workers and isolated FMUs then
    run on the same module and give the same floats, also when the caller
    imported Exudyn itself before the plant (which loads the checked module).
    """
    os.environ.setdefault(EXUDYN_CHOICE_VARIABLE, "fast" if exudyn_module() == "exudynCPPfast" else "checked")


def exudyn_module() -> str | None:
    """The name of Exudyn's compiled module this process loaded (``"exudynCPPfast"`` or ``"exudynCPP"``), None before."""
    module = sys.modules.get("exudyn")
    return None if module is None else getattr(module, "_compiledModuleName", "exudynCPP")
