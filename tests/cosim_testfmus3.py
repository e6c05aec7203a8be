"""An FMI 3.0 co-simulation test FMU, written as C source and compiled at test time.

``C3Dahlquist`` is the Dahlquist equation of :mod:`cosim_testfmus` (``dx/dt = k x + u``,
each step integrated exactly for an input held over the step:
``x(t+h) = e^{kh} x(t) + (e^{kh} - 1)/k u``) with FMI 3 types: Float64 ``x`` (output),
``u`` (input), ``k``, ``x0``, ``t_fail`` and ``t_terminate`` (parameters); a Float32 input
``uf`` added to ``u`` and a Float32 output ``xf = (float) x``; a UInt64 output ``steps``
counting completed steps (so that FMI 3 types other than Float64 and Int32 go through the
engine too).

* From ``t >= t_fail`` its ``fmi3DoStep`` logs ``"C3Dahlquist: failure injected at t=..."``
  with status error and returns ``fmi3Error``.
* From ``t >= t_terminate`` it completes the step and returns ``fmi3OK`` with
  ``terminateSimulation = true`` (the FMU asks to end the simulation).

The source is written against fmpy's FMI 3 headers (fmpy/c-code/fmi3Functions.h, which
``fmpy compile`` puts on the include path) with a ``sources/buildDescription.xml``, and
defines every function of the FMI 3 API: fmpy's ``FMU3Slave`` resolves all of them when
it loads the library. The ones this model does not support return ``fmi3Error``.
"""

from __future__ import annotations

import subprocess
import sys
import uuid
import zipfile
from pathlib import Path

from cosim_testfmus import fmi_stubs

__all__ = ["build_fmi3_fmu", "C3_SOURCE"]

C3_SOURCE = r'''
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi3Functions.h"

/* value references: 0 time, 1 x, 2 u, 3 k, 4 x0, 5 t_fail, 6 t_terminate (Float64);
   7 xf (output), 8 uf (input) (Float32); 9 steps (UInt64) */
#define NR 7
#define VR_XF 7
#define VR_UF 8
#define VR_STEPS 9

typedef struct {
    double r[NR];
    fmi3Float32 uf;
    fmi3UInt64 steps;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Model;

static void start_values(Model *m) {
    m->r[0] = 0.0; m->r[1] = 1.0; m->r[2] = 0.0; m->r[3] = -1.0; m->r[4] = 1.0; m->r[5] = 1e300;
    m->r[6] = 1e300; m->uf = 0.0f; m->steps = 0;
}

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) { return fmi3OK; }

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback log) { return NULL; }
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference req[],
                                         size_t nReq, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    Model *m = (Model *)calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->env = env;
    m->log = log;
    start_values(m);
    return m;
}
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String res,
                                               fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback clock, fmi3LockPreemptionCallback lock,
                                               fmi3UnlockPreemptionCallback unlock) { return NULL; }
void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stopDef, fmi3Float64 stop) {
    ((Model *)c)->r[0] = start;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { Model *m = (Model *)c; m->r[1] = m->r[4]; return fmi3OK; }
fmi3Status fmi3EnterEventMode(fmi3Instance c) { return fmi3Error; }
fmi3Status fmi3Terminate(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { start_values((Model *)c); return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Model *m = (Model *)c;
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) { if (vr[i] >= NR) return fmi3Error; v[i] = m->r[vr[i]]; }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[],
                          size_t nv) {
    Model *m = (Model *)c;
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) { if (vr[i] == 0 || vr[i] >= NR) return fmi3Error; m->r[vr[i]] = v[i]; }
    return fmi3OK;
}
fmi3Status fmi3GetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) { if (vr[i] != VR_STEPS) return fmi3Error; v[i] = ((Model *)c)->steps; }
    return fmi3OK;
}
fmi3Status fmi3SetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 v[],
                         size_t nv) { return n ? fmi3Error : fmi3OK; }

#define NONE(T, N) \
fmi3Status fmi3Get##N(fmi3Instance c, const fmi3ValueReference vr[], size_t n, T v[], size_t nv) \
    { return n ? fmi3Error : fmi3OK; } \
fmi3Status fmi3Set##N(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const T v[], size_t nv) \
    { return n ? fmi3Error : fmi3OK; }
fmi3Status fmi3GetFloat32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float32 v[], size_t nv) {
    Model *m = (Model *)c;
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_XF) v[i] = (fmi3Float32)m->r[1];
        else if (vr[i] == VR_UF) v[i] = m->uf;
        else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float32 v[],
                          size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) { if (vr[i] != VR_UF) return fmi3Error; ((Model *)c)->uf = v[i]; }
    return fmi3OK;
}
NONE(fmi3Int8, Int8)
NONE(fmi3UInt8, UInt8)
NONE(fmi3Int16, Int16)
NONE(fmi3UInt16, UInt16)
NONE(fmi3Int32, Int32)
NONE(fmi3UInt32, UInt32)
NONE(fmi3Int64, Int64)
NONE(fmi3Boolean, Boolean)
NONE(fmi3String, String)

/*FMI3_UNUSED*/
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noPrior,
                      fmi3Boolean *eventNeeded, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *lastTime) {
    Model *m = (Model *)c;
    *eventNeeded = fmi3False;
    *terminate = fmi3False;
    *early = fmi3False;
    *lastTime = t;
    if (t >= m->r[5] - 1e-12) {
        char msg[128];
        snprintf(msg, sizeof msg, "C3Dahlquist: failure injected at t=%g", t);
        if (m->log) m->log(m->env, fmi3Error, "logStatusError", msg);
        return fmi3Error;
    }
    double k = m->r[3];
    double a = exp(k * h);
    double b = k != 0.0 ? (a - 1.0) / k : h;
    m->r[1] = a * m->r[1] + b * (m->r[2] + (double)m->uf);
    m->r[0] = t + h;
    m->steps += 1;
    *lastTime = t + h;
    if (t >= m->r[6] - 1e-12) *terminate = fmi3True;
    return fmi3OK;
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t) { return fmi3Error; }
'''
C3_SOURCE = C3_SOURCE.replace("/*FMI3_UNUSED*/\n", fmi_stubs(3))  # the FMI 3 functions it does not use

_NAME = "C3Dahlquist"

_MODEL_DESCRIPTION = f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{_NAME}"
  instantiationToken="{{{uuid.uuid5(uuid.NAMESPACE_URL, _NAME)}}}" generationTool="workbench tests"
  variableNamingConvention="flat">
  <CoSimulation modelIdentifier="{_NAME}" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="false" canSerializeFMUState="false" providesIntermediateUpdate="false"
    canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="x" valueReference="1" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="u" valueReference="2" causality="input" variability="continuous" start="0.0"/>
    <Float64 name="k" valueReference="3" causality="parameter" variability="fixed" start="-1.0"/>
    <Float64 name="x0" valueReference="4" causality="parameter" variability="fixed" start="1.0"/>
    <Float64 name="t_fail" valueReference="5" causality="parameter" variability="fixed" start="1e300"/>
    <Float64 name="t_terminate" valueReference="6" causality="parameter" variability="fixed" start="1e300"/>
    <Float32 name="xf" valueReference="7" causality="output" variability="continuous" initial="calculated"/>
    <Float32 name="uf" valueReference="8" causality="input" variability="continuous" start="0.0"/>
    <UInt64 name="steps" valueReference="9" causality="output" variability="discrete" initial="exact" start="0"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1" dependencies=""/>
    <Output valueReference="7" dependencies=""/>
    <Output valueReference="9" dependencies=""/>
    <InitialUnknown valueReference="1" dependencies="4"/>
    <InitialUnknown valueReference="7" dependencies="4"/>
  </ModelStructure>
</fmiModelDescription>
'''

_BUILD_DESCRIPTION = f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{_NAME}">
    <SourceFileSet language="C99">
      <SourceFile name="model.c"/>
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>
'''


def build_fmi3_fmu(out_dir: Path) -> Path:
    """Write the ``C3Dahlquist`` source FMU into ``out_dir`` and compile it with ``fmpy compile``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{_NAME}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", _MODEL_DESCRIPTION)
        z.writestr("sources/buildDescription.xml", _BUILD_DESCRIPTION)
        z.writestr("sources/model.c", C3_SOURCE)
    fmpy = Path(sys.executable).with_name("fmpy")
    p = subprocess.run([str(fmpy), "compile", str(fmu)], capture_output=True, text=True, cwd=out_dir)
    if p.returncode != 0:
        raise RuntimeError(f"fmpy compile {fmu.name} failed:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    return fmu


#: The FMI 3 functions the test FMUs do not use (most return an error), from tests/fmi_stubs.c: the other C
#: test FMUs (the fault FMUs, the validate FMUs) take them from here.
FMI3_UNUSED = fmi_stubs(3)
