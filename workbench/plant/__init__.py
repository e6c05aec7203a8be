"""The Exudyn virtual prototype of the 3-PRS (the paper's ADAMS model), steppable for co-simulation.

Importing this package does not import Exudyn; the model is built on
:meth:`Plant.reset`. Use :class:`Plant` with :class:`PlantOptions`.

Modules: :mod:`~workbench.plant.plant` (the steppable plant),
:mod:`~workbench.plant.options`, :mod:`~workbench.plant.outputs`,
:mod:`~workbench.plant.plant_errors`, :mod:`~workbench.plant.solver` (the implicit
solver and its Jacobian policy), :mod:`~workbench.plant.multibody` (the Exudyn
model), :mod:`~workbench.plant.friction_connectors` and :mod:`~workbench.plant.transmission` (the
friction connectors and the rig's transmission and ripple in that model),
:mod:`~workbench.plant.exudyn_import` (the first import of Exudyn).
"""

from workbench.plant.plant_errors import PlantError, PlantInputError, PlantSolverError
from workbench.plant.options import PlantOptions
from workbench.plant.outputs import BodyStates, PlantOutputs
from workbench.plant.plant import Plant

__all__ = ["Plant", "PlantOptions", "PlantOutputs", "BodyStates", "PlantError", "PlantInputError", "PlantSolverError"]
