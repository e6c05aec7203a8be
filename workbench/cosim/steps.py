"""One communication step per master algorithm, over the FMUs' plans; and the timing wrappers of the raw calls.

* Gauss-Seidel (default): FMUs in declared order; FMU k's inputs are set from
  the latest outputs (those of FMUs before it in the sweep are already at
  ``t + h``), then it steps and its outputs are read.
* Jacobi: every input is set from the outputs at ``t``, then all FMUs step,
  then all outputs are read.

Each :class:`Algorithm` has its ``step`` and its ``complete``: after an FMU
asked to terminate in the middle of a step, finish that step for the others.
A step does no name lookups, builds no dicts or strings and allocates nothing
on the real-signal path; what it calls is each plan's ``put``, ``step`` and
``get`` (:mod:`workbench.cosim.plan`), checking each status, and it adds the
doStep wall time to a :class:`Clock` (``RunResult.do_step_time_s``). The
optional profile of the gets and sets is not in the step: :func:`timed_io`
wraps the raw calls.

Where every plan holds its raw calls unwrapped (FMI 2, reals only), the
master runs :mod:`workbench.cosim.native_sweep` instead: these steps in C, the
same calls with the same floats; these functions are the definition it is
tested against, and the loop of every other run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Sequence

from workbench.cosim.plan import FMUPlan
from workbench.fmi.instance import TerminationRequest
from workbench.fmi.status import WARNING

__all__ = ["Clock", "timed_io", "put_inputs", "get_outputs", "Algorithm", "ALGORITHM_STEPS", "gauss_seidel_step",
           "jacobi_step", "complete_gauss_seidel", "complete_jacobi"]


class Clock:
    """Wall time accumulated inside the FMUs' calls, s.

    Attributes
    ----------
    step : float
        Inside doStep (accumulated by the step functions).
    io : float
        Inside the raw gets and sets (accumulated only by calls wrapped with :func:`timed_io`).
    """

    __slots__ = ("step", "io")

    def __init__(self) -> None:
        self.step = 0.0
        self.io = 0.0


def timed_io(call: Callable[[], int] | None, clock: Clock) -> Callable[[], int] | None:
    """``call`` (a raw get or set) that adds its wall time to ``clock.io``; None stays None."""
    if call is None:
        return None
    pc = time.perf_counter

    def io_timed() -> int:
        t0 = pc()
        st = call()
        clock.io += pc() - t0
        return st

    return io_timed


def put_inputs(p: FMUPlan) -> None:
    """Set every input of ``p`` from the signal vector (outside the step functions: initialisation, completion)."""
    if p.put is not None:
        st = p.put()
        if st > WARNING:
            p.instance.check(st, "setReal")


def get_outputs(p: FMUPlan) -> None:
    """Get every needed output of ``p`` into the signal vector (outside the step functions)."""
    if p.get is not None:
        st = p.get()
        if st > WARNING:
            p.instance.check(st, "getReal")


def gauss_seidel_step(plans: Sequence[FMUPlan], t: float, h: float, clock: Clock) -> None:
    """One Gauss-Seidel step from ``t``: set, step and get each FMU in turn (doStep time into ``clock``)."""
    # put_inputs / get_outputs written out: this is the default algorithm's loop, and the two calls per
    # FMU and step they would add show in bench/instructions.py (the Jacobi step below calls them)
    pc = time.perf_counter
    for p in plans:
        put = p.put
        if put is not None:
            st = put()
            if st > WARNING:
                p.instance.check(st, "setReal")
        t0 = pc()
        st = p.step(t, h, 1)
        clock.step += pc() - t0
        if st > WARNING:
            p.instance.check_step(st, t, h)
        get = p.get
        if get is not None:
            st = get()
            if st > WARNING:
                p.instance.check(st, "getReal")


def jacobi_step(plans: Sequence[FMUPlan], t: float, h: float, clock: Clock) -> None:
    """One Jacobi step from ``t``: set every FMU's inputs, step every FMU, get every FMU's outputs."""
    pc = time.perf_counter
    for p in plans:
        put_inputs(p)
    for p in plans:
        t0 = pc()
        st = p.step(t, h, 1)
        clock.step += pc() - t0
        if st > WARNING:
            p.instance.check_step(st, t, h)
    for p in plans:
        get_outputs(p)


def _step_rest(p: FMUPlan, t: float, h: float) -> None:
    """Step ``p``; a further request to terminate in the same step is the same end."""
    try:
        p.instance.check_step(p.step(t, h, 1), t, h)
    except TerminationRequest:
        pass


def complete_gauss_seidel(plans: Sequence[FMUPlan], k: int, t: float, h: float) -> None:
    """After FMU ``k`` asked to terminate in the step from ``t``: get its outputs, then set, step and get the rest."""
    get_outputs(plans[k])
    for p in plans[k + 1:]:
        put_inputs(p)
        _step_rest(p, t, h)
        get_outputs(p)


def complete_jacobi(plans: Sequence[FMUPlan], k: int, t: float, h: float) -> None:
    """After FMU ``k`` asked to terminate in the step from ``t``: step the FMUs after it, then get every output."""
    for p in plans[k + 1:]:
        _step_rest(p, t, h)
    for p in plans:
        get_outputs(p)


@dataclass(frozen=True)
class Algorithm:
    """A master algorithm: its step and how it completes a step an FMU asked to end in."""

    step: Callable[[Sequence[FMUPlan], float, float, Clock], None]
    complete: Callable[[Sequence[FMUPlan], int, float, float], None]


#: The algorithm of each name a scenario may give (:data:`workbench.cosim.scenario_types.ALGORITHMS`).
ALGORITHM_STEPS = {
    "gauss-seidel": Algorithm(gauss_seidel_step, complete_gauss_seidel),
    "jacobi": Algorithm(jacobi_step, complete_jacobi),
}
