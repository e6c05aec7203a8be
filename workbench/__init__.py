"""Virtual prototyping workbench for model-based control of the 3-PRS parallel robot.

The package face imports nothing heavy: Exudyn, fmpy and pythonfmu are imported
only by the subpackages that need them (``workbench.plant``, ``workbench.cosim``,
``workbench.fmu``).
"""

from workbench.errors import WorkbenchError

__all__ = ["WorkbenchError", "__version__"]

__version__ = "0.1.0"
