"""The plant FMUs take any communication step FMI lets a host take: 1e-13 s, shorter than the solver's step, zero.

The plant declares ``canHandleVariableCommunicationStepSize``; a host such as OMSimulator accumulates its
time and ends with a step of about 1e-13 s. Each case is stepped through fmpy at the end of a run and in
its middle, and compared with the same run without the odd step.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from numpy.testing import assert_allclose

from workbench.fmu.builder import build_fmu
from workbench.plant.plant import MIN_STEP_FRACTION

HOLD = 128.5  # N per slider: about the holding force, so the platform moves slowly (a few mm/s)


def _run(name: str, steps: list[float]) -> tuple[float, np.ndarray]:
    """Step the plant FMU ``name`` through ``steps``; the final time and ``q1..q3, dq1..dq3``."""
    fmu = build_fmu(name)
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    where = extract(fmu)
    inst = FMU2Slave(guid=md.guid, unzipDirectory=where, modelIdentifier=md.coSimulation.modelIdentifier,
                     instanceName="plant")
    try:
        inst.instantiate(loggingOn=True)
        inst.setupExperiment(startTime=0.0)
        inst.enterInitializationMode()
        inst.exitInitializationMode()
        inst.setReal([vr[f"tau{i}"] for i in (1, 2, 3)], [HOLD] * 3)
        t = 0.0
        for h in steps:
            inst.doStep(currentCommunicationPoint=t, communicationStepSize=h)  # raises on any status but OK
            t += h
        out = inst.getReal([vr[n] for n in ("q1", "q2", "q3", "dq1", "dq2", "dq3")])
        inst.terminate()
    finally:
        inst.freeInstance()
        shutil.rmtree(where, ignore_errors=True)
    return t, np.array(out)


#: Odd steps: what OMSimulator's accumulated time gives, shorter than the solver's step, zero, and one
#: just at and one just below the shortest step the solver is given (MIN_STEP_FRACTION of 1 ms).
ODD = {"1e-13": 1e-13, "2e-12": 2.15e-12, "3e-4": 3e-4, "zero": 0.0, "at_min": MIN_STEP_FRACTION * 1e-3,
       "below_min": 0.5 * MIN_STEP_FRACTION * 1e-3}


@pytest.mark.parametrize("name", ["plant", "rig_plant"])
@pytest.mark.parametrize("where", ["end", "middle"])
@pytest.mark.parametrize("odd", list(ODD))
def test_odd_communication_step(name, where, odd):
    h = ODD[odd]
    base = [1e-3] * 20
    steps = base + [h] if where == "end" else base[:10] + [h] + base[10:]
    t, state = _run(name, steps)
    assert t == pytest.approx(sum(steps), abs=1e-15)
    t_ref, ref = _run(name, base)
    assert np.all(np.isfinite(state))
    # Against the run without the odd step: the extra time h moves the state by about h times the speed
    # (below 1 mm/s here) and the force's effect over it; mid-run the solver's step pattern changes, and
    # its error with it: a step just at the shortest one solved kicks the velocities by ~1e-8 m/s, a
    # 3e-4 s step changes them by ~1e-6 m/s and the positions by ~3e-7 m (measured; the 1 ms solver's
    # own velocity error is 2e-7 m/s).
    assert_allclose(state[:3], ref[:3], rtol=0, atol=1e-9 + 1e-2 * h)
    assert_allclose(state[3:], ref[3:], rtol=0, atol=1e-7 + 1e-1 * h)
