"""C test FMUs that end a simulation on purpose, written here and compiled at test time with ``fmpy compile``.

* ``Stair2`` (FMI 2) and ``Stair3`` (FMI 3): the logic of the Modelica Association's
  Stair test model, written from its documented behaviour. An integer output
  ``counter`` starts at 1 and increases by 1 at every whole second; when it
  reaches 10 (at t = 9 s) the FMU asks to end the simulation: FMI 2 by
  returning ``fmi2Discard`` from ``fmi2DoStep`` with
  ``fmi2GetBooleanStatus(fmi2Terminated)`` true and ``fmi2LastSuccessfulTime``
  the time reached; FMI 3 by returning ``fmi3OK`` with ``terminateSimulation``.
  A time event inside a communication step ends the step there.
* ``Fault`` (FMI 2): output ``y = t`` (the time reached), input ``u`` with output
  ``yu = u``, a string parameter ``label`` (stored, unused); from ``t >= t_fault`` its ``fmi2DoStep`` does what the parameter ``mode``
  says: 1 segmentation fault, 2 ``exit(3)``, 3 hang (sleeps forever), 4 ``y``
  becomes NaN, 5 ``abort()``, 6 return ``fmi2Discard`` without asking to terminate.
* ``Crash`` (FMI 2): ``Fault`` whose defaults (``mode = 1``, ``t_fault = 0``) crash the first step.
* ``Ints3`` (FMI 3): Int64 output ``i64``, UInt64 output ``u64`` (start values from
  the parameters ``i64_start``, ``u64_start``, incremented by ``inc`` each step),
  Int8 input ``i8`` echoed to Int8 output ``i8_out``, Int64 input ``i64_in`` echoed to
  ``i64_echo``, Float32 input ``f32`` echoed to ``f32_out``; and a Float64 array output ``arr``
  of 3 elements.
"""

from __future__ import annotations

import re
import subprocess
import sys
import uuid
import zipfile
from pathlib import Path

from cosim_testfmus import FMI2_UNUSED
from cosim_testfmus3 import FMI3_UNUSED

__all__ = ["build_fault_fmus", "STAIR_STOP", "STAIR_STEP"]

#: The Stair model's default experiment.
STAIR_STOP = 10.0
STAIR_STEP = 0.2

FMI2_HEAD = r'''
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <stdio.h>
#include <unistd.h>
#include "fmi2Functions.h"

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
void fmi2FreeInstance(fmi2Component c) { free(c); }
/*FMI2_UNUSED*/
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { return fmi2Error; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { return fmi2Error; }
#define NONE(T, N) \
fmi2Status fmi2Get##N(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) { return n ? fmi2Error : fmi2OK; } \
fmi2Status fmi2Set##N(fmi2Component c, const fmi2ValueReference vr[], size_t n, const T v[]) { return n ? fmi2Error : fmi2OK; }
NONE(fmi2Boolean, Boolean)
'''
FMI2_HEAD = FMI2_HEAD.replace("/*FMI2_UNUSED*/\n", FMI2_UNUSED)  # the FMI 2 functions it does not use

STAIR2 = FMI2_HEAD + r'''
NONE(fmi2String, String)
typedef struct { int counter; double time, next_event; int terminated; } Model;

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn) {
    Model *m = (Model *)calloc(1, sizeof(Model));
    if (m) { m->counter = 1; m->next_event = 1.0; }
    return m;
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop) {
    Model *m = (Model *)c; m->time = start; m->next_event = floor(start) + 1.0; return fmi2OK;
}
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { Model *m = (Model *)c; m->counter = 1; m->time = 0; m->next_event = 1.0;
                                        m->terminated = 0; return fmi2OK; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != 0) return fmi2Error; v[i] = ((Model *)c)->counter; }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior) {
    Model *m = (Model *)c;
    double end = t + h, eps = 1e-9 * (1.0 + fabs(end));
    if (m->terminated) return fmi2Error;
    while (m->next_event <= end + eps) {  /* time events inside the step: the counter goes up */
        m->time = m->next_event;
        m->next_event += 1.0;
        m->counter += 1;
        if (m->counter >= 10) { m->terminated = 1; return fmi2Discard; }  /* the step ends at the event */
    }
    m->time = end;
    return fmi2OK;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s == fmi2LastSuccessfulTime) { *v = ((Model *)c)->time; return fmi2OK; }
    return fmi2Error;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    if (s == fmi2Terminated) { *v = ((Model *)c)->terminated ? fmi2True : fmi2False; return fmi2OK; }
    return fmi2Error;
}
'''

FAULT2 = FMI2_HEAD + r'''
#include <signal.h>
/* reals: 0 y (output), 1 t_fault, 2 mode (parameters), 3 u (input), 4 yu (output); string: 0 label (parameter) */
typedef struct { double r[5]; double time; char label[256]; } Model;

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != 0) return fmi2Error; v[i] = ((Model *)c)->label; }
    return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 0) return fmi2Error;
        strncpy(((Model *)c)->label, v[i] ? v[i] : "", 255);
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn) {
    Model *m = (Model *)calloc(1, sizeof(Model));
    if (m) { m->r[1] = 1e300; }
    return m;
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop) {
    Model *m = (Model *)c; m->time = start; m->r[0] = start; return fmi2OK;
}
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Model *m = (Model *)c;
    m->r[4] = m->r[3];
    for (size_t i = 0; i < n; i++) { if (vr[i] >= 5) return fmi2Error; v[i] = m->r[vr[i]]; }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Model *m = (Model *)c;
    for (size_t i = 0; i < n; i++) { if (vr[i] >= 5 || vr[i] == 0 || vr[i] == 4) return fmi2Error; m->r[vr[i]] = v[i]; }
    return fmi2OK;
}
NONE(fmi2Integer, Integer)
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior) {
    Model *m = (Model *)c;
    if (t >= m->r[1] - 1e-12) {
        int mode = (int)m->r[2];
        if (mode == 1) { volatile int *p = NULL; *p = 1; }
        if (mode == 2) exit(3);
        if (mode == 3) for (;;) sleep(1);
        if (mode == 4) { m->r[0] = NAN; m->time = t + h; return fmi2OK; }
        if (mode == 5) abort();
        if (mode == 6) return fmi2Discard;
    }
    m->time = t + h;
    m->r[0] = t + h;
    return fmi2OK;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s == fmi2LastSuccessfulTime) { *v = ((Model *)c)->time; return fmi2OK; }
    return fmi2Error;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    if (s == fmi2Terminated) { *v = fmi2False; return fmi2OK; }
    return fmi2Error;
}
'''


def _fmi3_stubs() -> str:
    """The FMI 3 functions these models do not use (returning errors), taken from C3Dahlquist's source."""
    return FMI3_UNUSED


FMI3_HEAD = r'''
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) { return fmi3OK; }
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback log) { return NULL; }
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String res,
                                               fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback clock, fmi3LockPreemptionCallback lock,
                                               fmi3UnlockPreemptionCallback unlock) { return NULL; }
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterEventMode(fmi3Instance c) { return fmi3Error; }
fmi3Status fmi3Terminate(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t) { return fmi3Error; }
#define NONE(T, N) \
fmi3Status fmi3Get##N(fmi3Instance c, const fmi3ValueReference vr[], size_t n, T v[], size_t nv) \
    { return n ? fmi3Error : fmi3OK; } \
fmi3Status fmi3Set##N(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const T v[], size_t nv) \
    { return n ? fmi3Error : fmi3OK; }
NONE(fmi3UInt8, UInt8)
NONE(fmi3Int16, Int16)
NONE(fmi3UInt16, UInt16)
NONE(fmi3UInt32, UInt32)
NONE(fmi3Boolean, Boolean)
NONE(fmi3String, String)
'''

STAIR3 = FMI3_HEAD + r'''
typedef struct { fmi3Int32 counter; double time, next_event; } Model;

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference req[],
                                         size_t nReq, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    Model *m = (Model *)calloc(1, sizeof(Model));
    if (m) { m->counter = 1; m->next_event = 1.0; }
    return m;
}
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stopDef, fmi3Float64 stop) {
    Model *m = (Model *)c; m->time = start; m->next_event = floor(start) + 1.0; return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { Model *m = (Model *)c; m->counter = 1; m->time = 0; m->next_event = 1.0;
                                       return fmi3OK; }
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != 0) return fmi3Error; v[i] = ((Model *)c)->time; }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[],
                          size_t nv) { return n ? fmi3Error : fmi3OK; }
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[], size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != 1) return fmi3Error; v[i] = ((Model *)c)->counter; }
    return fmi3OK;
}
fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 v[], size_t nv)
    { return n ? fmi3Error : fmi3OK; }
NONE(fmi3Float32, Float32)
NONE(fmi3Int8, Int8)
NONE(fmi3Int64, Int64)
NONE(fmi3UInt64, UInt64)
''' + _fmi3_stubs() + r'''
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noPrior,
                      fmi3Boolean *eventNeeded, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *lastTime) {
    Model *m = (Model *)c;
    double end = t + h, eps = 1e-9 * (1.0 + fabs(end));
    *eventNeeded = fmi3False; *terminate = fmi3False; *early = fmi3False;
    while (m->next_event <= end + eps) {
        m->time = m->next_event;
        m->next_event += 1.0;
        m->counter += 1;
        if (m->counter >= 10) { *terminate = fmi3True; *lastTime = m->time; return fmi3OK; }
    }
    m->time = end;
    *lastTime = end;
    return fmi3OK;
}
'''

INTS3 = FMI3_HEAD + r'''
/* 0 time (Float64); 1 i64 (Int64 out); 2 u64 (UInt64 out); 3 i64_start (Int64 par); 4 u64_start (UInt64 par);
   5 inc (Int64 par); 6 i8 (Int8 in); 7 i8_out (Int8 out); 8 f32 (Float32 in); 9 f32_out (Float32 out);
   10 arr (Float64[3] out); 11 i64_in (Int64 in); 12 i64_echo (Int64 out) */
typedef struct { double time; fmi3Int64 i64, i64_start, inc, i64_in; fmi3UInt64 u64, u64_start; fmi3Int8 i8;
                 fmi3Float32 f32; double arr[3]; } Model;

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference req[],
                                         size_t nReq, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    Model *m = (Model *)calloc(1, sizeof(Model));
    if (m) { m->inc = 1; m->arr[0] = 1; m->arr[1] = 2; m->arr[2] = 3; }
    return m;
}
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stopDef, fmi3Float64 stop) {
    ((Model *)c)->time = start; return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Model *m = (Model *)c; m->i64 = m->i64_start; m->u64 = m->u64_start; return fmi3OK;
}
fmi3Status fmi3Reset(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Model *m = (Model *)c; size_t k = 0;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 0) { if (k >= nv) return fmi3Error; v[k++] = m->time; }
        else if (vr[i] == 10) { for (int j = 0; j < 3; j++) { if (k >= nv) return fmi3Error; v[k++] = m->arr[j]; } }
        else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[],
                          size_t nv) { return n ? fmi3Error : fmi3OK; }
fmi3Status fmi3GetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int64 v[], size_t nv) {
    Model *m = (Model *)c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 1) v[i] = m->i64; else if (vr[i] == 3) v[i] = m->i64_start; else if (vr[i] == 5) v[i] = m->inc;
        else if (vr[i] == 11) v[i] = m->i64_in; else if (vr[i] == 12) v[i] = m->i64_in; else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int64 v[], size_t nv) {
    Model *m = (Model *)c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 3) m->i64_start = v[i]; else if (vr[i] == 5) m->inc = v[i]; else if (vr[i] == 11) m->i64_in = v[i];
        else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3GetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 v[], size_t nv) {
    Model *m = (Model *)c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 2) v[i] = m->u64; else if (vr[i] == 4) v[i] = m->u64_start; else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 v[], size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != 4) return fmi3Error; ((Model *)c)->u64_start = v[i]; }
    return fmi3OK;
}
fmi3Status fmi3GetInt8(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int8 v[], size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != 6 && vr[i] != 7) return fmi3Error; v[i] = ((Model *)c)->i8; }
    return fmi3OK;
}
fmi3Status fmi3SetInt8(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int8 v[], size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != 6) return fmi3Error; ((Model *)c)->i8 = v[i]; }
    return fmi3OK;
}
fmi3Status fmi3GetFloat32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float32 v[], size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != 8 && vr[i] != 9) return fmi3Error; v[i] = ((Model *)c)->f32; }
    return fmi3OK;
}
fmi3Status fmi3SetFloat32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float32 v[],
                          size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != 8) return fmi3Error; ((Model *)c)->f32 = v[i]; }
    return fmi3OK;
}
NONE(fmi3Int32, Int32)
''' + _fmi3_stubs() + r'''
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noPrior,
                      fmi3Boolean *eventNeeded, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *lastTime) {
    Model *m = (Model *)c;
    *eventNeeded = fmi3False; *terminate = fmi3False; *early = fmi3False;
    m->i64 += m->inc;
    m->u64 += (fmi3UInt64)m->inc;
    m->time = t + h;
    *lastTime = t + h;
    return fmi3OK;
}
'''


def _md2(name: str, variables: str, structure: str) -> str:
    return f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{{{uuid.uuid5(uuid.NAMESPACE_URL, name)}}}"
  generationTool="workbench tests" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true">
    <SourceFiles><File name="model.c"/></SourceFiles>
  </CoSimulation>
  <DefaultExperiment startTime="0" stopTime="{STAIR_STOP}" stepSize="{STAIR_STEP}"/>
  <ModelVariables>
{variables}
  </ModelVariables>
  <ModelStructure>
{structure}
  </ModelStructure>
</fmiModelDescription>
'''


def _md3(name: str, variables: str, structure: str) -> str:
    return f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{name}"
  instantiationToken="{{{uuid.uuid5(uuid.NAMESPACE_URL, name)}}}" generationTool="workbench tests"
  variableNamingConvention="flat">
  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="false" canSerializeFMUState="false" providesIntermediateUpdate="false"
    canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
  <DefaultExperiment startTime="0" stopTime="{STAIR_STOP}" stepSize="{STAIR_STEP}"/>
  <ModelVariables>
{variables}
  </ModelVariables>
  <ModelStructure>
{structure}
  </ModelStructure>
</fmiModelDescription>
'''


#: The Fault model with defaults that crash its first step (for tools that run an FMU with its defaults).
CRASH2 = FAULT2.replace("if (m) { m->r[1] = 1e300; }", "if (m) { m->r[1] = 0.0; m->r[2] = 1.0; }")
assert CRASH2 != FAULT2

MODELS = {
    "Stair2": (2, STAIR2, _md2("Stair2", '''    <ScalarVariable name="counter" valueReference="0" causality="output" variability="discrete" initial="exact">
      <Integer start="1"/></ScalarVariable>''', '''    <Outputs><Unknown index="1"/></Outputs>''')),
    "Fault": (2, FAULT2, _md2("Fault", "\n".join(
        f'    <ScalarVariable name="{n}" valueReference="{i}" causality="{c}" variability="{v}"{ini}><Real{st}/></ScalarVariable>'
        for i, (n, c, v, ini, st) in enumerate([
            ("y", "output", "continuous", ' initial="exact"', ' start="0"'),
            ("t_fault", "parameter", "fixed", ' initial="exact"', ' start="1e300"'),
            ("mode", "parameter", "fixed", ' initial="exact"', ' start="0"'),
            ("u", "input", "continuous", "", ' start="0"'),
            ("yu", "output", "continuous", ' initial="calculated"', "")]))
        + '\n    <ScalarVariable name="label" valueReference="0" causality="parameter" variability="fixed">'
          '<String start=""/></ScalarVariable>',
        '''    <Outputs><Unknown index="1"/><Unknown index="5" dependencies="4"/></Outputs>
    <InitialUnknowns><Unknown index="5" dependencies="4"/></InitialUnknowns>''')),
    "Crash": None,  # filled below: Fault's description under another name
    "Stair3": (3, STAIR3, _md3("Stair3", '''    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Int32 name="counter" valueReference="1" causality="output" variability="discrete" initial="exact" start="1"/>''',
                               '''    <Output valueReference="1"/>''')),
    "Ints3": (3, INTS3, _md3("Ints3", '''    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Int64 name="i64" valueReference="1" causality="output" variability="discrete" initial="calculated"/>
    <UInt64 name="u64" valueReference="2" causality="output" variability="discrete" initial="calculated"/>
    <Int64 name="i64_start" valueReference="3" causality="parameter" variability="fixed" start="0"/>
    <UInt64 name="u64_start" valueReference="4" causality="parameter" variability="fixed" start="0"/>
    <Int64 name="inc" valueReference="5" causality="parameter" variability="fixed" start="1"/>
    <Int8 name="i8" valueReference="6" causality="input" variability="discrete" start="0"/>
    <Int8 name="i8_out" valueReference="7" causality="output" variability="discrete" initial="calculated"/>
    <Float32 name="f32" valueReference="8" causality="input" variability="continuous" start="0"/>
    <Float32 name="f32_out" valueReference="9" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="arr" valueReference="10" causality="output" variability="continuous" initial="calculated">
      <Dimension start="3"/></Float64>
    <Int64 name="i64_in" valueReference="11" causality="input" variability="discrete" start="0"/>
    <Int64 name="i64_echo" valueReference="12" causality="output" variability="discrete" initial="calculated"/>''',
                             "\n".join(f'    <Output valueReference="{v}"/>' for v in (1, 2, 7, 9, 10, 12)))),
}

MODELS["Crash"] = (2, CRASH2, MODELS["Fault"][2].replace('"Fault"', '"Crash"').replace(
    str(uuid.uuid5(uuid.NAMESPACE_URL, "Fault")), str(uuid.uuid5(uuid.NAMESPACE_URL, "Crash"))))

_BUILD3 = '''<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{name}">
    <SourceFileSet language="C99"><SourceFile name="model.c"/></SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>
'''

_CACHE: dict[str, dict[str, Path]] = {}


def build_fault_fmus(out_dir: Path) -> dict[str, Path]:
    """Build (once per process) every FMU of this module into ``out_dir``; return name -> path."""
    if "fmus" in _CACHE:
        return _CACHE["fmus"]
    out_dir.mkdir(parents=True, exist_ok=True)
    fmpy = Path(sys.executable).with_name("fmpy")
    built = {}
    for name, (version, source, md) in MODELS.items():
        fmu = out_dir / f"{name}.fmu"
        with zipfile.ZipFile(fmu, "w") as z:
            z.writestr("modelDescription.xml", md)
            z.writestr("sources/model.c", source)
            if version == 3:
                z.writestr("sources/buildDescription.xml", _BUILD3.format(name=name))
        p = subprocess.run([str(fmpy), "compile", str(fmu)], capture_output=True, text=True, cwd=out_dir)
        if p.returncode != 0:
            errors = "\n".join(line for line in (p.stdout + p.stderr).splitlines() if re.search("error", line, re.I))
            raise RuntimeError(f"fmpy compile {fmu.name} failed:\n{errors[-4000:]}")
        built[name] = fmu
    _CACHE["fmus"] = built
    return built
