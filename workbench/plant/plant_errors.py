"""The plant's errors: bad input, or a step the solver could not take."""

from __future__ import annotations

from workbench.errors import WorkbenchError

__all__ = ["PlantError", "PlantInputError", "PlantSolverError"]


class PlantError(WorkbenchError):
    """The plant cannot go on: bad input or a failed step."""


class PlantInputError(PlantError):
    """An input to the plant (force, step, option) is not what it needs."""


class PlantSolverError(PlantError):
    """The Exudyn solver failed to advance the plant (no convergence, non-finite state)."""
