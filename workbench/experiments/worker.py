"""What a simulation worker process runs when it starts: kept apart so that starting one imports nothing else.

A worker of :func:`~workbench.experiments.data.simulation_pool` is spawned:
it imports the module of its initializer and then that of each task
(:func:`~workbench.experiments.runs.simulate_timed`). The initializer lives
here, not in :mod:`.data`, whose imports (the excitation checks, and with
them scipy.linalg: about 0.25 s of CPU time per worker) a simulation does not
need.
"""

from __future__ import annotations

__all__ = ["end_without_finalizers"]


def end_without_finalizers() -> None:
    """A simulation worker ends with ``os._exit`` once its interpreter has shut down its Python side.

    pythonfmu 0.7's binary reads memory it already freed when the process's C
    libraries are finalised (it aborts about one exit in ten to twenty, with
    "corrupted double-linked list"); the worker's results are sent by then,
    so skipping the C finalisers loses nothing and keeps the message away.
    """
    import atexit
    import os

    atexit.register(os._exit, 0)
