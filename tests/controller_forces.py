"""Test helper: a controller's forces on the same inputs from its Python law and from a controller FMU.

Shared by the native-controller tests (tests/test_fmu_native.py, tests/test_native_parametric.py):
``u`` holds one row per 1 ms sample, ``q, dq, qd, dqd, ddqd`` of the three legs side by side.
"""

from __future__ import annotations

import numpy as np

from workbench.control.controller import Controller

__all__ = ["fmu_forces", "python_forces"]

#: The controller FMUs' inputs, in the column order of ``u``.
INPUTS = [f"{n}{i}" for n in ("q", "dq", "qd", "dqd", "ddqd") for i in (1, 2, 3)]


def python_forces(spec, proto, u: np.ndarray) -> np.ndarray:
    """The Python law's forces (N), one row per row of ``u``."""
    ctrl = Controller(spec, proto.geometry, proto)
    return np.array([ctrl.torque(*(tuple(row[3 * k:3 * k + 3]) for k in range(5))) for row in u])


def fmu_forces(path, u: np.ndarray, params: dict[str, float] | None = None) -> np.ndarray:
    """The FMI 2 controller FMU's forces (N) through fmpy, its Real parameters ``params`` set at initialisation."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="native")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    if params:
        fmu.setReal([vr[k] for k in params], list(params.values()))
    fmu.exitInitializationMode()
    out = []
    for k, row in enumerate(u):
        fmu.setReal([vr[n] for n in INPUTS], list(row))
        fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
        out.append(fmu.getReal([vr["tau1"], vr["tau2"], vr["tau3"]]))
    fmu.terminate()
    fmu.freeInstance()
    return np.array(out)
