"""FMI 2.0 and 3.0 co-simulation FMUs the workbench did not write, compiled from C at test time, for ``validate``.

They use what third-party FMUs use and the workbench's own FMUs do not, all
legal: variables without units, an output ``initial="approx"``, FMI 2
aliases, integer, boolean and string variables, events inside a step, a
resource file read at instantiation, and in FMI 3 an array variable sized by
a structural parameter.

* ``C2Ball`` (FMI 2.0): a ball bouncing on the ground, ``h'' = -g``, each step
  integrated exactly in pieces between its impacts (state events inside
  ``fmi2DoStep``, ``v := -e v`` at ``h = 0``). Real output ``h`` (m,
  ``initial="approx"``, start 1) with a local alias ``height`` (the same value
  reference), output ``v`` without a unit, Integer output ``bounces``,
  Boolean output ``contact`` (in contact during the last step), String
  parameter ``label``, Real parameters ``e`` (no unit) and ``h0`` (m), and
  the Enumeration parameter ``mode`` (type ``BallMode``: 1 ``elastic``, the
  impacts keep the speed; 2 ``damped``, the default, ``v := -e v``). ``g`` is
  read at instantiation from ``resources/gravity.txt`` (its absence is an
  instantiation error with a message).
* ``C3Stair`` (FMI 3.0): a counter that steps at time events every
  ``period`` seconds (inside ``fmi3DoStep``). Int32 output ``counter``,
  Boolean output ``tick`` (an event in the last step), String parameter
  ``label``, UInt64 structural parameter ``n`` = 2 sizing the Float64 array
  parameter ``gains`` and the array output ``y = gains * counter``, Float64
  output ``level = counter + offset`` without a unit, ``offset`` read at
  instantiation from ``resources/offset.txt``.

Their default experiments step past an event (an impact at 0.45 s in a 0.5 s
step; a stair at 0.2 s in a 0.25 s step), so one validation step crosses one.
"""

from __future__ import annotations

import subprocess
import sys
import uuid
import zipfile
from pathlib import Path

from cosim_testfmus import FMI2_UNUSED
from cosim_testfmus3 import FMI3_UNUSED

__all__ = ["build_validate_fmus", "C2BALL_DESCRIPTION", "C3STAIR_DESCRIPTION"]

C2BALL_SOURCE = r'''
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

/* Real: 0 h, 1 v, 2 e, 3 h0; Integer: 0 bounces, 1 mode (enumeration); Boolean: 0 contact; String: 0 label */
typedef struct {
    double r[4];
    double g, time;
    int bounces, contact, mode;
    char label[64];
    const fmi2CallbackFunctions *cb;
} Model;

static void start(Model *m) {
    m->r[0] = 1.0; m->r[1] = 0.0; m->r[2] = 0.7; m->r[3] = 1.0;
    m->bounces = 0; m->contact = 0; m->mode = 2;
    snprintf(m->label, sizeof m->label, "ball");
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn) {
    char path[4096];
    FILE *f;
    Model *m;
    const char *dir = res;
    if (dir && strncmp(dir, "file://", 7) == 0) dir += 7;
    if (dir && strncmp(dir, "localhost", 9) == 0) dir += 9;
    snprintf(path, sizeof path, "%s/gravity.txt", dir ? dir : ".");
    m = (Model *)calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->cb = cb;
    start(m);
    f = fopen(path, "r");
    if (!f || fscanf(f, "%lf", &m->g) != 1) {
        if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError",
                                         "C2Ball: cannot read the resource %s", path);
        if (f) fclose(f);
        free(m);
        return NULL;
    }
    fclose(f);
    return m;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDef, fmi2Real t1) { ((Model *)c)->time = t0; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { Model *m = (Model *)c; m->r[0] = m->r[3]; m->r[1] = 0.0; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { start((Model *)c); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    for (size_t i = 0; i < n; i++) { if (vr[i] > 3) return fmi2Error; v[i] = ((Model *)c)->r[vr[i]]; }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    for (size_t i = 0; i < n; i++) { if (vr[i] < 2 || vr[i] > 3) return fmi2Error; ((Model *)c)->r[vr[i]] = v[i]; }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] > 1) return fmi2Error;
        v[i] = vr[i] == 0 ? ((Model *)c)->bounces : ((Model *)c)->mode;
    }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != 1 || v[i] < 1 || v[i] > 2) return fmi2Error; ((Model *)c)->mode = v[i]; }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != 0) return fmi2Error; v[i] = ((Model *)c)->contact; }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != 0) return fmi2Error; v[i] = ((Model *)c)->label; }
    return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 0) return fmi2Error;
        snprintf(((Model *)c)->label, sizeof ((Model *)c)->label, "%s", v[i] ? v[i] : "");
    }
    return fmi2OK;
}
/*FMI2_UNUSED*/
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior) {
    Model *m = (Model *)c;
    double left = h, g = m->g;
    m->contact = 0;
    while (left > 0.0) {
        double x = m->r[0], v = m->r[1];
        /* time to the next impact: x + v s - g s^2 / 2 = 0, s > 0 */
        double s = (v + sqrt(v * v + 2.0 * g * (x > 0.0 ? x : 0.0))) / g;
        if (s > left || s <= 1e-12) {
            m->r[0] = x + v * left - 0.5 * g * left * left;
            m->r[1] = v - g * left;
            if (m->r[0] < 0.0) { m->r[0] = 0.0; m->r[1] = 0.0; }
            break;
        }
        m->r[0] = 0.0;                       /* the event: impact */
        m->r[1] = -(m->mode == 1 ? 1.0 : m->r[2]) * (v - g * s);
        m->bounces += 1;
        m->contact = 1;
        left -= s;
    }
    m->time = t + h;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s == fmi2LastSuccessfulTime) { *v = ((Model *)c)->time; return fmi2OK; }
    return fmi2Error;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { return fmi2Error; }
'''
C2BALL_SOURCE = C2BALL_SOURCE.replace("/*FMI2_UNUSED*/\n", FMI2_UNUSED)  # the FMI 2 functions it does not use

C2BALL_DESCRIPTION = f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="C2Ball" guid="{{{uuid.uuid5(uuid.NAMESPACE_URL, 'C2Ball')}}}"
  generationTool="workbench tests" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="C2Ball" canHandleVariableCommunicationStepSize="true">
    <SourceFiles><File name="model.c"/></SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="BallMode">
      <Enumeration><Item name="elastic" value="1"/><Item name="damped" value="2"/></Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logStatusError"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="3" stepSize="0.5"/>
  <ModelVariables>
    <ScalarVariable name="h" valueReference="0" causality="output" variability="continuous" initial="approx">
      <Real start="1" unit="m"/></ScalarVariable>
    <ScalarVariable name="height" valueReference="0" causality="local" variability="continuous" initial="calculated">
      <Real unit="m"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="1" causality="output" variability="continuous" initial="calculated">
      <Real/></ScalarVariable>
    <ScalarVariable name="e" valueReference="2" causality="parameter" variability="fixed" description="restitution">
      <Real start="0.7"/></ScalarVariable>
    <ScalarVariable name="h0" valueReference="3" causality="parameter" variability="fixed">
      <Real start="1" unit="m"/></ScalarVariable>
    <ScalarVariable name="bounces" valueReference="0" causality="output" variability="discrete" initial="exact">
      <Integer start="0"/></ScalarVariable>
    <ScalarVariable name="contact" valueReference="0" causality="output" variability="discrete" initial="exact">
      <Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="label" valueReference="0" causality="parameter" variability="fixed">
      <String start="ball"/></ScalarVariable>
    <ScalarVariable name="mode" valueReference="1" causality="parameter" variability="fixed">
      <Enumeration declaredType="BallMode" start="2"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="3" dependencies=""/>
      <Unknown index="6" dependencies=""/>
      <Unknown index="7" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="1" dependencies="5"/>
      <Unknown index="3" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
'''

C3STAIR_SOURCE = r'''
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"

/* Float64: 0 time, 1 period, 2 gains[n], 3 y[n], 4 level; Int32: 5 counter; Boolean: 6 tick;
   String: 7 label; UInt64: 8 n (structural parameter) */
#define N 2
typedef struct {
    double time, period, gains[N], offset;
    int counter, tick;
    char label[64];
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Model;

static void start(Model *m) {
    m->time = 0.0; m->period = 0.2; m->gains[0] = 1.0; m->gains[1] = 2.0;
    m->counter = 0; m->tick = 0;
    snprintf(m->label, sizeof m->label, "stair");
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
    char path[4096];
    FILE *f;
    Model *m = (Model *)calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->env = env;
    m->log = log;
    start(m);
    snprintf(path, sizeof path, "%s/offset.txt", res ? res : ".");  /* FMI 3: a directory path */
    f = fopen(path, "r");
    if (!f || fscanf(f, "%lf", &m->offset) != 1) {
        char msg[4200];
        snprintf(msg, sizeof msg, "C3Stair: cannot read the resource %s", path);
        if (log) log(env, fmi3Error, "logStatusError", msg);
        if (f) fclose(f);
        free(m);
        return NULL;
    }
    fclose(f);
    return m;
}
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String res,
                                               fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback clock, fmi3LockPreemptionCallback lock,
                                               fmi3UnlockPreemptionCallback unlock) { return NULL; }
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean stopDef, fmi3Float64 t1) { ((Model *)c)->time = t0; return fmi3OK; }
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3EnterEventMode(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { start((Model *)c); return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Model *m = (Model *)c;
    size_t k = 0;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case 0: if (k >= nv) return fmi3Error; v[k++] = m->time; break;
        case 1: if (k >= nv) return fmi3Error; v[k++] = m->period; break;
        case 2: for (int j = 0; j < N; j++) { if (k >= nv) return fmi3Error; v[k++] = m->gains[j]; } break;
        case 3: for (int j = 0; j < N; j++) { if (k >= nv) return fmi3Error; v[k++] = m->gains[j] * m->counter; } break;
        case 4: if (k >= nv) return fmi3Error; v[k++] = m->counter + m->offset; break;
        default: return fmi3Error;
        }
    }
    return k == nv ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    Model *m = (Model *)c;
    size_t k = 0;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 1 && k < nv) m->period = v[k++];
        else if (vr[i] == 2 && k + N <= nv) { for (int j = 0; j < N; j++) m->gains[j] = v[k++]; }
        else return fmi3Error;
    }
    return k == nv ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) { if (vr[i] != 5) return fmi3Error; v[i] = ((Model *)c)->counter; }
    return fmi3OK;
}
fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Boolean v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) { if (vr[i] != 6) return fmi3Error; v[i] = ((Model *)c)->tick; }
    return fmi3OK;
}
fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3String v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) { if (vr[i] != 7) return fmi3Error; v[i] = ((Model *)c)->label; }
    return fmi3OK;
}
fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3String v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 7) return fmi3Error;
        snprintf(((Model *)c)->label, sizeof ((Model *)c)->label, "%s", v[i] ? v[i] : "");
    }
    return fmi3OK;
}
fmi3Status fmi3GetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) { if (vr[i] != 8) return fmi3Error; v[i] = N; }
    return fmi3OK;
}
fmi3Status fmi3SetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) { if (vr[i] != 8 || v[i] != N) return fmi3Error; }  /* one size compiled in */
    return fmi3OK;
}

#define NONE(T, N_) \
fmi3Status fmi3Get##N_(fmi3Instance c, const fmi3ValueReference vr[], size_t n, T v[], size_t nv) \
    { return n ? fmi3Error : fmi3OK; } \
fmi3Status fmi3Set##N_(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const T v[], size_t nv) \
    { return n ? fmi3Error : fmi3OK; }
NONE(fmi3Float32, Float32)
NONE(fmi3Int8, Int8)
NONE(fmi3UInt8, UInt8)
NONE(fmi3Int16, Int16)
NONE(fmi3UInt16, UInt16)
NONE(fmi3UInt32, UInt32)
NONE(fmi3Int64, Int64)
fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 v[], size_t nv)
    { return n ? fmi3Error : fmi3OK; }
fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Boolean v[], size_t nv)
    { return n ? fmi3Error : fmi3OK; }
/*FMI3_UNUSED*/
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noPrior,
                      fmi3Boolean *eventNeeded, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *lastTime) {
    Model *m = (Model *)c;
    int before = m->counter;
    *eventNeeded = fmi3False;
    *terminate = fmi3False;
    *early = fmi3False;
    /* time events at k * period inside the step, handled here (no event mode) */
    m->counter = (int)floor((t + h) / m->period + 1e-9);
    m->tick = m->counter != before;
    m->time = t + h;
    *lastTime = t + h;
    return fmi3OK;
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t) { return fmi3Error; }
'''
# The FMI 3 functions Stair does not use, shared with the co-simulation tests' C3Dahlquist, except that
# Configuration Mode is entered and left (its structural parameter n is set there)
for _line in ("fmi3EnterConfigurationMode(fmi3Instance c) { return fmi3Error; }",
              "fmi3ExitConfigurationMode(fmi3Instance c) { return fmi3Error; }"):
    assert _line in FMI3_UNUSED, _line  # the replacements below must hit
C3STAIR_SOURCE = C3STAIR_SOURCE.replace("/*FMI3_UNUSED*/\n", FMI3_UNUSED.replace(
    "fmi3EnterConfigurationMode(fmi3Instance c) { return fmi3Error; }",
    "fmi3EnterConfigurationMode(fmi3Instance c) { return fmi3OK; }").replace(
    "fmi3ExitConfigurationMode(fmi3Instance c) { return fmi3Error; }",
    "fmi3ExitConfigurationMode(fmi3Instance c) { return fmi3OK; }"))

C3STAIR_DESCRIPTION = f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="C3Stair"
  instantiationToken="{{{uuid.uuid5(uuid.NAMESPACE_URL, 'C3Stair')}}}" generationTool="workbench tests"
  variableNamingConvention="flat">
  <CoSimulation modelIdentifier="C3Stair" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="false" canSerializeFMUState="false" providesIntermediateUpdate="false"
    canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.25"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="period" valueReference="1" causality="parameter" variability="fixed" start="0.2" unit="s"/>
    <Float64 name="gains" valueReference="2" causality="parameter" variability="tunable" start="1 2">
      <Dimension valueReference="8"/>
    </Float64>
    <Float64 name="y" valueReference="3" causality="output" variability="discrete" initial="calculated">
      <Dimension valueReference="8"/>
    </Float64>
    <Float64 name="level" valueReference="4" causality="output" variability="discrete" initial="calculated"/>
    <Int32 name="counter" valueReference="5" causality="output" variability="discrete" initial="exact" start="0"/>
    <Boolean name="tick" valueReference="6" causality="output" variability="discrete" initial="exact" start="false"/>
    <String name="label" valueReference="7" causality="parameter" variability="fixed"><Start value="stair"/></String>
    <UInt64 name="n" valueReference="8" causality="structuralParameter" variability="fixed" start="2"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="3" dependencies=""/>
    <Output valueReference="4" dependencies=""/>
    <Output valueReference="5" dependencies=""/>
    <Output valueReference="6" dependencies=""/>
    <InitialUnknown valueReference="3" dependencies="2"/>
    <InitialUnknown valueReference="4" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
'''

_BUILD3 = '''<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="C3Stair">
    <SourceFileSet language="C99">
      <SourceFile name="model.c"/>
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>
'''


def _compile(fmu: Path) -> Path:
    fmpy = Path(sys.executable).with_name("fmpy")
    p = subprocess.run([str(fmpy), "compile", str(fmu)], capture_output=True, text=True, cwd=fmu.parent)
    if p.returncode != 0:
        raise RuntimeError(f"fmpy compile {fmu.name} failed:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    return fmu


def build_validate_fmus(out_dir: Path) -> dict[str, Path]:
    """Write and compile ``C2Ball`` and ``C3Stair`` into ``out_dir``; name -> path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    ball = out_dir / "C2Ball.fmu"
    with zipfile.ZipFile(ball, "w") as z:
        z.writestr("modelDescription.xml", C2BALL_DESCRIPTION)
        z.writestr("sources/model.c", C2BALL_SOURCE)
        z.writestr("resources/gravity.txt", "9.81\n")
    stair = out_dir / "C3Stair.fmu"
    with zipfile.ZipFile(stair, "w") as z:
        z.writestr("modelDescription.xml", C3STAIR_DESCRIPTION)
        z.writestr("sources/buildDescription.xml", _BUILD3)
        z.writestr("sources/model.c", C3STAIR_SOURCE)
        z.writestr("resources/offset.txt", "0.5\n")
    return {"C2Ball": _compile(ball), "C3Stair": _compile(stair)}
