"""Observers of a run: what watches the master's loop without being the loop (progress, profiling, hooks, checks).

The master (:meth:`workbench.cosim.master.System.run`) steps and records;
everything else that happens during a run is an :class:`Observer`, one
interface for all (as libcosim's observers are one interface beside its
execution). The master calls, on every observer of the run, in order:

* :meth:`Observer.phase` before each set-up phase and call outside the loop
  (loading, instantiating, initialisation, terminating): the child process's
  watchdog (:mod:`workbench.cosim.isolate`) names the call that hung;
* :meth:`Observer.instantiated` once the signal plan is built: an observer
  may wrap the plan's raw calls (the watchdog's marks, :class:`IOProfiler`);
* :meth:`Observer.started` right before the first communication step;
* :meth:`Observer.step_complete` every :attr:`Observer.interval` steps
  (0: never; the loop compares one integer per step, so an observer that
  does not ask for steps costs nothing there);
* :meth:`Observer.ended` right after the last step (or the failed one),
  before the FMUs are freed;
* :meth:`Observer.finished` with the recorded rows, after the FMUs are
  freed: it may return a :class:`Finding` (a problem that fails the run or
  is a warning), as :class:`NonFiniteCheck` does.

The observers built from :class:`~workbench.cosim.master.MasterOptions`
(``progress``, ``profile``, ``loop_hooks``) come first
(:func:`observers_from_options`), then ``MasterOptions.observers``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

from workbench.cosim.steps import timed_io

if TYPE_CHECKING:
    from workbench.cosim.master import MasterOptions, System

__all__ = ["Finding", "Observer", "ProgressObserver", "LoopHooks", "IOProfiler", "NonFiniteCheck",
           "observers_from_options", "step_observers"]


@dataclass(frozen=True)
class Finding:
    """A problem an observer found in a run: one line, and whether it fails the run (else a warning)."""

    message: str
    fatal: bool


class Observer:
    """The interface every observer of a run has; each method does nothing unless overridden.

    Attributes
    ----------
    interval : int
        Steps between :meth:`step_complete` calls; 0: never called.
    """

    interval: int = 0

    def phase(self, k: int, call: str) -> None:
        """The master is about to make ``call`` (one of :data:`workbench.cosim.isolate.CALLS`) on FMU ``k``."""

    def instantiated(self, system: System) -> None:
        """Every FMU is instantiated and ``system.signals`` is built (its raw calls may be wrapped here)."""

    def started(self, system: System) -> None:
        """Initialisation is done; the first communication step follows."""

    def step_complete(self, steps: int, t: float) -> None:
        """``steps`` communication steps are complete, the simulated time is ``t``."""

    def ended(self, system: System, steps: int, t: float) -> None:
        """The loop ended (the stop time, a terminate request or a failure) after ``steps`` steps, at ``t``."""

    def finished(self, system: System, rows: np.ndarray, times: np.ndarray) -> Finding | None:
        """The FMUs are freed; ``rows`` are the recorded signal vectors at ``times``. A Finding, or None."""
        return None


class ProgressObserver(Observer):
    """``progress(t, stop, wall_elapsed_s)`` every ``every`` steps and once at the end."""

    def __init__(self, progress: Callable[[float, float, float], None], every: int, stop: float = float("nan")):
        self.progress = progress
        self.interval = max(1, int(every))
        self.stop = stop  # the scenario's stop time, set when the run starts
        self.w0 = time.perf_counter()

    def started(self, system: System) -> None:
        self.stop = system.scenario.stop

    def step_complete(self, steps: int, t: float) -> None:
        self.progress(t, self.stop, time.perf_counter() - self.w0)

    def final(self, t: float, wall: float) -> None:
        """The last call: the simulated time reached and the run's wall time."""
        self.progress(t, self.stop, wall)


class LoopHooks(Observer):
    """``before()`` right before the first step, ``after()`` right after the last (``bench/instructions.py``
    switches valgrind's counting on and off with them)."""

    def __init__(self, before: Callable[[], None], after: Callable[[], None]):
        self.before, self.after = before, after
        self.on = False

    def started(self, system: System) -> None:
        self.before()
        self.on = True

    def ended(self, system: System, steps: int, t: float) -> None:
        if self.on:
            self.after()
            self.on = False


class IOProfiler(Observer):
    """Times the raw gets and sets (``RunResult.io_time_s``): wraps each plan's read and write."""

    def instantiated(self, system: System) -> None:
        for p in system.signals.plans:
            p.read, p.write = timed_io(p.read, system.clock), timed_io(p.write, system.clock)


class NonFiniteCheck(Observer):
    """A NaN or infinity in the recorded signal vectors: fatal in a routed or metric signal, else a warning.

    The first such value in time, then the first FMU in sweep order, is named with its variable and time.
    """

    def finished(self, system: System, rows: np.ndarray, times: np.ndarray) -> Finding | None:
        if not len(rows):
            return None
        ok = np.isfinite(rows[:, :-1])
        if ok.all():
            return None
        index = system.index
        names = {j: n for n, j in index.items()}
        sc = system.scenario
        vital = {c.src for c in sc.connections}
        if sc.metrics is not None:
            vital.update(sc.metrics.reference)
            vital.update(sc.metrics.actual)
        order = {s.name: i for i, s in enumerate(sc.fmus)}
        for fatal in (True, False):
            cols = np.array([j for j in range(ok.shape[1]) if j in names and (names[j] in vital) == fatal],
                            dtype=np.intp)
            if cols.size == 0:
                continue
            sub = ok[:, cols]
            if sub.all():
                continue
            r = int(np.argmin(sub.all(axis=1)))
            bad = [names[int(j)] for j in cols[~sub[r]]]
            first = min(bad, key=lambda n: order.get(n.partition(".")[0], 0))
            fmu, _, var = first.partition(".")
            others = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
            role = "routed or in the metrics" if fatal else "recorded"
            return Finding(f"FMU '{fmu}' ({system.models[fmu].path.name}): output '{var}' is "
                           f"{float(rows[r, index[first]])!r} at t={times[r]:.9g} s, a non-finite value {role}{others}",
                           fatal)
        return None


def observers_from_options(options: MasterOptions) -> list[Observer]:
    """The observers ``options`` asks for: profile, progress, loop hooks, the non-finite check, then its own."""
    out: list[Observer] = []
    if options.profile:
        out.append(IOProfiler())
    if options.progress is not None:
        out.append(ProgressObserver(options.progress, options.progress_every))
    if options.loop_hooks is not None:
        out.append(LoopHooks(*options.loop_hooks))
    out.append(NonFiniteCheck())
    out.extend(options.observers)
    return out


def step_observers(observers: Sequence[Observer]) -> list[Observer]:
    """The observers that ask for :meth:`Observer.step_complete` calls."""
    return [o for o in observers if getattr(o, "interval", 0) > 0]
