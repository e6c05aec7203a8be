"""What the plant simulates and how: :class:`PlantOptions`."""

from __future__ import annotations

import math
from dataclasses import dataclass

from workbench.plant.plant_errors import PlantInputError
from workbench.robot.rig import Ripple, Transmission

__all__ = ["PlantOptions", "LINEAR_SOLVERS"]

#: The linear solvers of Exudyn's Newton iteration a plant may use (``exudyn.LinearSolverType`` names).
LINEAR_SOLVERS = ("EigenDense", "EXUdense", "EigenSparse")


@dataclass(frozen=True)
class PlantOptions:
    """How the plant is simulated.

    Attributes
    ----------
    internal_step : float
        Step of the implicit integrator (s).
    spectral_radius : float
        Generalized-alpha spectral radius at infinite frequency (1: no
        numerical damping, energy-conserving trapezoidal rule for the
        unconstrained part; lower values damp high-frequency noise).
    newton_relative_tolerance : float
        Relative tolerance of the Newton iteration of each step.
    newton_absolute_tolerance : float
        Absolute tolerance of the Newton iteration.
    check_stroke : bool
        Raise :class:`~workbench.errors.WorkspaceError` when a slider leaves
        its stroke (the model has no end stops).
    stroke_margin : float
        How far past the stroke (m) a slider may go before that error.
    python_friction : bool
        Evaluate friction with a Python user function instead of the built-in
        C++ law (for cross-checks and benchmarks; same result).
    jacobian_max_age : int
        Keep the factorised Newton Jacobian across internal steps for at most
        this many steps (1: a new one every step). See
        :class:`~workbench.plant.solver.JacobianPolicy`.
    jacobian_update_iterations : int
        Also compute a new Jacobian when the previous internal step needed at
        least this many Newton iterations (the old one has gone stale).
    transmission : workbench.robot.rig.Transmission or None
        The rig's elastic transmission: the actuator inertia ``J`` as a
        motor-side coordinate per leg joined to its slider by the ball screw's
        axial stiffness and damping, the actuator force on the motor side
        (see :mod:`workbench.plant.transmission`). The plant starts at rest in
        equilibrium under gravity (springs preloaded by ``G(q0)``). None (the
        default): the rigid transmission of Prototypes 1-3, exactly as before.
    ripple : workbench.robot.rig.Ripple or None
        The rig's friction ripple at the screw pitch, on the motor-side
        position (a Python force function; see ``bench/plant.py`` for its cost).
    linear_solver : str
        Exudyn's linear solver of the Newton iteration (:data:`LINEAR_SOLVERS`):
        ``"EigenDense"`` (the default, Eigen's dense LU), ``"EXUdense"`` (Exudyn's
        own, which inverts the matrix; the plant's solver before, about 4 % more
        instructions per step) or ``"EigenSparse"``. All give the converged
        Newton solution: results agree to the Newton tolerance, not bit for bit.
    """

    internal_step: float = 1e-3
    spectral_radius: float = 0.9
    newton_relative_tolerance: float = 1e-8
    newton_absolute_tolerance: float = 1e-10
    check_stroke: bool = True
    stroke_margin: float = 0.0
    python_friction: bool = False
    jacobian_max_age: int = 20
    jacobian_update_iterations: int = 4
    transmission: Transmission | None = None
    ripple: Ripple | None = None
    linear_solver: str = "EigenDense"

    def __post_init__(self):
        for name in ("internal_step", "newton_relative_tolerance", "newton_absolute_tolerance"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise PlantInputError(f"plant option {name}: expected a positive finite number, got {value!r}")
        for name in ("jacobian_max_age", "jacobian_update_iterations"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise PlantInputError(f"plant option {name}: expected an integer >= 1, got {value!r}")
        if not 0.0 <= self.spectral_radius <= 1.0:
            raise PlantInputError(f"plant option spectral_radius: expected a number in [0, 1], got {self.spectral_radius!r}")
        if self.transmission is not None and not isinstance(self.transmission, Transmission):
            raise PlantInputError(f"plant option transmission: expected a workbench.robot.rig.Transmission or None, "
                                  f"got {type(self.transmission).__name__}")
        if self.linear_solver not in LINEAR_SOLVERS:
            raise PlantInputError(f"plant option linear_solver: expected one of {', '.join(LINEAR_SOLVERS)}, "
                                  f"got {self.linear_solver!r}")
        if self.ripple is not None and not isinstance(self.ripple, Ripple):
            raise PlantInputError(f"plant option ripple: expected a workbench.robot.rig.Ripple or None, "
                                  f"got {type(self.ripple).__name__}")
