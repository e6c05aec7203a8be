"""The plant's time integration: Exudyn's implicit solver, set up once per reset, and its Jacobian policy.

One persistent ``exudyn.MainSolverImplicitSecondOrder`` (generalized-alpha)
per reset; each communication step moves its end time and calls
``SolveSteps``, which takes internal steps of ``PlantOptions.internal_step``.
The factorised Newton Jacobian is kept across steps (:class:`JacobianPolicy`)
instead of being rebuilt at every ``SolveSteps`` call, the largest saving per
step.
"""

from __future__ import annotations

from dataclasses import dataclass

from workbench.plant.options import PlantOptions

__all__ = ["JacobianPolicy", "ImplicitSolver", "implicit_solver"]


class JacobianPolicy:
    """When the Newton iteration of an internal step gets a new Jacobian (Exudyn ``InitializeStep`` user function).

    Exudyn's ``SolveSteps`` requests a new Jacobian at the start of every call,
    that is every communication step, and keeps it (modified Newton) for the
    internal steps within that call. With a 1 ms communication step that means
    a new Jacobian and factorisation every step, the largest single cost of a
    step (each of the two costs several Newton iterations, Prototype 3). This replaces the solver's ``InitializeStep``
    (which only advances the time, sets it in the system and, for features
    the plant does not use, runs pre-step functions and the renderer) and
    decides itself, independently of where communication steps fall:

    * a new Jacobian at the first step, when the last one is
      ``max_age`` internal steps old, or when the previous step needed
      ``update_iterations`` or more Newton iterations;
    * otherwise the last factorised Jacobian is kept.

    The answer stays the converged Newton solution to the same tolerances (a
    stale Jacobian only costs iterations; Exudyn's modified Newton still
    recomputes it when the contraction is poor), so the results agree with a
    new Jacobian per step to the Newton tolerance, and results do not depend
    on the communication step. Measured (Prototype 3, 1 ms): 2.4 Newton
    iterations per step with a new Jacobian every step, 3.1 with this policy
    (max_age 20, update_iterations 4), one Jacobian every ~8 steps.

    Parameters
    ----------
    max_age : int
        Internal steps a Jacobian is kept at most.
    update_iterations : int
        Newton iterations of the previous step from which a new Jacobian is taken.
    solver
        The ``exudyn.MainSolverImplicitSecondOrder`` it decides for.
    mbs
        The Exudyn ``MainSystem`` that solver integrates.
    """

    __slots__ = ("max_age", "update_iterations", "age", "last_count", "first", "it", "conv", "set_time")

    def __init__(self, max_age: int, update_iterations: int, solver, mbs):
        self.max_age = max_age
        self.update_iterations = update_iterations
        self.age = 0
        self.last_count = -1
        self.first = True
        # The solver's iteration and convergence records and the system time
        # setter, fetched once: each pybind attribute access builds a new wrapper.
        self.it = solver.it
        self.conv = solver.conv
        self.set_time = mbs.systemData.SetTime

    def __call__(self, solver, mbs, settings) -> bool:
        solver.UpdateCurrentTime(mbs, settings)
        it = self.it
        self.set_time(it.currentTime)
        count = it.newtonJacobiCount
        if count != self.last_count:  # a Jacobian was computed during the last step
            self.age = 0
        self.age += 1
        update = self.first or self.age > self.max_age or it.newtonSteps >= self.update_iterations
        self.first = False
        if update:
            self.age = 0
        self.conv.jacobianUpdateRequested = update
        self.last_count = count + 1 if update else count
        return True


@dataclass(frozen=True)
class ImplicitSolver:
    """Exudyn's implicit solver for one model and the settings it runs with.

    Attributes
    ----------
    solver
        The ``exudyn.MainSolverImplicitSecondOrder`` (not yet initialised).
    settings
        Its ``exudyn.SimulationSettings``.
    """

    solver: object
    settings: object


def implicit_solver(options: PlantOptions, mbs) -> ImplicitSolver:
    """The generalized-alpha solver for ``mbs`` as ``options`` asks, with the Jacobian policy installed.

    Parameters
    ----------
    options : PlantOptions
        Internal step, spectral radius, Newton tolerances and Jacobian policy.
    mbs
        The assembled Exudyn ``MainSystem``; Exudyn must already be imported
        (:func:`~workbench.plant.exudyn_import.load_exudyn`).

    Returns
    -------
    ImplicitSolver
    """
    import exudyn as exu

    settings = exu.SimulationSettings()
    ti = settings.timeIntegration
    ti.numberOfSteps = 1
    ti.endTime = options.internal_step
    ti.verboseMode = 0
    ti.stepInformation = 0
    ti.generalizedAlpha.spectralRadius = options.spectral_radius
    ti.newton.relativeTolerance = options.newton_relative_tolerance
    ti.newton.absoluteTolerance = options.newton_absolute_tolerance
    ti.adaptiveStep = True
    settings.solution.file.write = False
    settings.solution.sensors.active = False
    # Default: Eigen's dense LU (partial pivoting) of the Newton matrix (24 ODE2 + 21 constraint rows):
    # its factorisation and solves cost less than those of EXUdense (which inverts the matrix
    # explicitly); the plant step ~6 % fewer instructions and ~4 % fewer estimated cycles (callgrind
    # with cache and branch simulation; EigenSparse counts fewer instructions still, but mispredicts
    # more branches and ran no faster), the same converged answer to the Newton tolerance (the state
    # differs from EXUdense's by ~3e-13 over 300 steps, tests/data/plant_reference.py).
    settings.linearSolver.solverType = getattr(exu.LinearSolverType, options.linear_solver)
    solver = exu.MainSolverImplicitSecondOrder()
    if options.jacobian_max_age > 1:
        solver.SetUserFunctionInitializeStep(
            mbs, JacobianPolicy(options.jacobian_max_age, options.jacobian_update_iterations, solver, mbs))
    return ImplicitSolver(solver, settings)
