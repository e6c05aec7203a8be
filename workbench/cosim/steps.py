"""One communication step per master algorithm, over the FMUs' plans; and the timing wrappers of the raw calls.

* Gauss-Seidel (default): FMUs in declared order; FMU k's inputs are set from
  the latest outputs (those of FMUs before it in the sweep are already at
  ``t + h``), then it steps and its outputs are read.
* Jacobi: every input is set from the outputs at ``t``, then all FMUs step,
  then all outputs are read.

Each :class:`Algorithm` has its ``step`` and its ``complete``: after an FMU
asked to terminate in the middle of a step, finish that step for the others.
A step does no name lookups, builds no dicts or strings and allocates nothing
on the real-signal path; what it calls is each plan's ``set_inputs``,
``step`` and ``get_outputs`` (:mod:`workbench.cosim.plan`). Timing is not in
the step: :func:`timed_step` and :func:`timed_io` wrap the raw calls.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Sequence

from workbench.cosim.plan import FMUPlan
from workbench.fmi.instance import TerminationRequest

__all__ = ["Clock", "timed_step", "timed_io", "Algorithm", "ALGORITHM_STEPS", "gauss_seidel_step", "jacobi_step",
           "complete_gauss_seidel", "complete_jacobi"]


class Clock:
    """Wall time accumulated inside the FMUs' calls, s.

    Attributes
    ----------
    step : float
        Inside doStep.
    io : float
        Inside the raw gets and sets (accumulated only by calls wrapped with :func:`timed_io`).
    """

    __slots__ = ("step", "io")

    def __init__(self) -> None:
        self.step = 0.0
        self.io = 0.0


def timed_step(step: Callable[[float, float, int], int], clock: Clock) -> Callable[[float, float, int], int]:
    """``step`` that adds its wall time to ``clock.step``."""
    pc = time.perf_counter

    def step_timed(t: float, h: float, flag: int) -> int:
        t0 = pc()
        st = step(t, h, flag)
        clock.step += pc() - t0
        return st

    return step_timed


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


def gauss_seidel_step(plans: Sequence[FMUPlan], t: float, h: float) -> None:
    """One Gauss-Seidel step from ``t``: set, step and get each FMU in turn."""
    for p in plans:
        if p.set_inputs is not None:
            p.set_inputs()
        st = p.step(t, h, 1)
        if st > 1:
            p.instance.check_step(st, t, h)
        if p.get_outputs is not None:
            p.get_outputs()


def jacobi_step(plans: Sequence[FMUPlan], t: float, h: float) -> None:
    """One Jacobi step from ``t``: set every FMU's inputs, step every FMU, get every FMU's outputs."""
    for p in plans:
        if p.set_inputs is not None:
            p.set_inputs()
    for p in plans:
        st = p.step(t, h, 1)
        if st > 1:
            p.instance.check_step(st, t, h)
    for p in plans:
        if p.get_outputs is not None:
            p.get_outputs()


def _step_rest(p: FMUPlan, t: float, h: float) -> None:
    """Step ``p``; a further request to terminate in the same step is the same end."""
    try:
        p.instance.check_step(p.step(t, h, 1), t, h)
    except TerminationRequest:
        pass


def complete_gauss_seidel(plans: Sequence[FMUPlan], k: int, t: float, h: float) -> None:
    """After FMU ``k`` asked to terminate in the step from ``t``: get its outputs, then set, step and get the rest."""
    if plans[k].get_outputs is not None:
        plans[k].get_outputs()
    for p in plans[k + 1:]:
        if p.set_inputs is not None:
            p.set_inputs()
        _step_rest(p, t, h)
        if p.get_outputs is not None:
            p.get_outputs()


def complete_jacobi(plans: Sequence[FMUPlan], k: int, t: float, h: float) -> None:
    """After FMU ``k`` asked to terminate in the step from ``t``: step the FMUs after it, then get every output."""
    for p in plans[k + 1:]:
        _step_rest(p, t, h)
    for p in plans:
        if p.get_outputs is not None:
            p.get_outputs()


@dataclass(frozen=True)
class Algorithm:
    """A master algorithm: its step and how it completes a step an FMU asked to end in."""

    step: Callable[[Sequence[FMUPlan], float, float], None]
    complete: Callable[[Sequence[FMUPlan], int, float, float], None]


#: The algorithm of each name a scenario may give (:data:`workbench.cosim.scenario_types.ALGORITHMS`).
ALGORITHM_STEPS = {
    "gauss-seidel": Algorithm(gauss_seidel_step, complete_gauss_seidel),
    "jacobi": Algorithm(jacobi_step, complete_jacobi),
}
