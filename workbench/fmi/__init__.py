"""The FMI import layer: reading, loading and driving FMUs (FMI 2.0 and 3.0, co-simulation) over fmpy.

The bottom of the workbench's FMU handling; it imports nothing of the
workbench but :mod:`workbench.errors`.

* :mod:`workbench.fmi.model_description`: model descriptions as typed objects (:func:`read_model`).
* :mod:`workbench.fmi.instance`: the instance protocol (:class:`FMUInstance`, :func:`open_instance`),
  implemented by :mod:`workbench.fmi.fmi2` and :mod:`workbench.fmi.fmi3`.
* :mod:`workbench.fmi.raw`: the raw fast path of the master's hot loop, the one module using fmpy's internals.
* :mod:`workbench.fmi.log`: the FMUs' log messages.
* :mod:`workbench.fmi.extract`: the extraction folders of runs.
* :mod:`workbench.fmi.child`: FMU code in a child process.
"""

from workbench.fmi.instance import FMUInstance, TerminationRequest, open_instance
from workbench.fmi.model_description import ModelInfo, VariableInfo, read_model

__all__ = ["FMUInstance", "TerminationRequest", "open_instance", "ModelInfo", "VariableInfo", "read_model"]
