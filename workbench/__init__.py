"""Virtual prototyping workbench for model-based control of the 3-PRS parallel robot.

The public API, imported on first use (PEP 562) so that ``import workbench``
imports nothing heavy (Exudyn, fmpy and pythonfmu come with the first call
that needs them)::

    from workbench import load_scenario, run_scenario, identify, run_batch, export_controller

* :func:`load_scenario` reads and checks a scenario file;
  :func:`run_scenario` runs it (one :class:`~workbench.cosim.run_result.RunResult` per run);
* :func:`identify` identifies Model 1 and Model 2 of a prototype
  (:class:`~workbench.experiments.job.IdentifiedPrototype`);
* :func:`run_batch` runs a matrix and writes its report
  (:class:`~workbench.batch.execute.BatchResult`);
* :func:`export_controller` writes a controller FMU from a
  :class:`ControllerExport`;
* :func:`robustness` runs the PD+ loop with draws from an identified model's
  covariance (:class:`RobustnessOptions`,
  :class:`~workbench.study.robustness_study.RobustnessResult`).

The results offer ``to_pandas()`` (pandas is optional: install it to use it)
and ``plot()`` (matplotlib).
"""

from __future__ import annotations

import importlib

from workbench.errors import WorkbenchError

__version__ = "0.1.0"

#: Public name -> the module it is taken from (:mod:`workbench.api`, the one layer this facade reaches).
_LAZY = {
    "load_scenario": "workbench.api",
    "run_scenario": "workbench.api",
    "identify": "workbench.api",
    "run_batch": "workbench.api",
    "export_controller": "workbench.api",
    "ControllerExport": "workbench.api",
    "MasterOptions": "workbench.api",
    "BatchOptions": "workbench.api",
    "IdentifyJob": "workbench.api",
    "robustness": "workbench.api",
    "RobustnessOptions": "workbench.api",
}

__all__ = ["WorkbenchError", "__version__", *_LAZY]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'workbench' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
