"""The Exudyn virtual prototype of the 3-PRS (the paper's ADAMS model), steppable for co-simulation.

Importing this package does not import Exudyn; the model is built on
:meth:`Plant.reset`. Use :class:`Plant` with :class:`PlantOptions`.
"""

from workbench.plant.plant import (
    BodyStates,
    Plant,
    PlantError,
    PlantInputError,
    PlantOptions,
    PlantOutputs,
    PlantSolverError,
)

__all__ = ["Plant", "PlantOptions", "PlantOutputs", "BodyStates", "PlantError", "PlantInputError", "PlantSolverError"]
