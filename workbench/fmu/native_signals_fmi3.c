/* FMI 3.0 co-simulation entry points of the native signal FMUs, over the model interface of native_signals.h.
 *
 * The same behaviour as native_signals_fmi2.c behind the FMI 3.0 API: Float64 and Int32 for the FMI 2
 * Reals and Integers (the same value references), String; the independent variable "time" at
 * VR_TIME (sensor_generated.h / trajectory_generated.h). Until fmi3ExitInitializationMode a get after
 * any set recomputes the initial outputs; a kept fault is reported at the exit (fmi3Error); a fault in
 * a step is logged and the step returns fmi3Discard, as does every later step. No physics here.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "native_signals.h"

extern const unsigned int SIGNAL_VR_TIME;

typedef struct {
    SignalModel *model;
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
    int before_exit, stale, initial_fault, failed;
    double time;
    char fault[512];
} Instance;

static void log_error(Instance *c, const char *message) {
    if (c->log) c->log(c->env, fmi3Error, "logStatusError", message);
}

static void refresh(Instance *c) {
    if (!c->stale) return;
    c->initial_fault = signal_initial_outputs(c->model, c->fault, sizeof c->fault);
    c->stale = 0;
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
    Instance *c;
    char *dir = NULL;
    if (token == NULL || strcmp(token, SIGNAL_GUID) != 0) {
        if (log) log(env, fmi3Error, "logStatusError", "wrong instantiation token");
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    if (res) {  /* FMI 3: a path, not a URI */
        size_t n = strlen(res);
        dir = (char *)malloc(n + 1);
        if (dir) { strcpy(dir, res); while (n > 1 && dir[n - 1] == '/') dir[--n] = 0; }
    }
    c->model = signal_new(dir);
    free(dir);
    if (!c->model) { free(c); return NULL; }
    c->log = log;
    c->env = env;
    c->before_exit = c->stale = 1;
    return c;
}
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String res,
                                               fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback clock, fmi3LockPreemptionCallback lock,
                                               fmi3UnlockPreemptionCallback unlock) { return NULL; }
void fmi3FreeInstance(fmi3Instance c) {
    if (!c) return;
    signal_free(((Instance *)c)->model);
    free(c);
}
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean stopDef, fmi3Float64 t1) {
    Instance *i = (Instance *)c;
    i->time = t0;
    signal_setup(i->model, t0);
    i->stale = 1;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Instance *i = (Instance *)c;
    i->stale = 1;
    refresh(i);
    i->before_exit = 0;
    if (i->initial_fault) { log_error(i, i->fault); return fmi3Error; }
    return fmi3OK;
}
fmi3Status fmi3EnterEventMode(fmi3Instance c) { return fmi3Error; }
fmi3Status fmi3Terminate(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) {
    Instance *i = (Instance *)c;
    signal_reset(i->model);
    i->before_exit = i->stale = 1;
    i->failed = i->initial_fault = 0;
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Instance *i = (Instance *)c; size_t k;
    if (nv != n) return fmi3Error;
    if (i->before_exit) refresh(i);
    for (k = 0; k < n; k++) {
        if (vr[k] == SIGNAL_VR_TIME) v[k] = i->time;
        else if (signal_get_real(i->model, vr[k], &v[k])) return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    Instance *i = (Instance *)c; size_t k;
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) if (signal_set_real(i->model, vr[k], v[k])) return fmi3Error;
    if (i->before_exit) i->stale = 1;
    return fmi3OK;
}
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[], size_t nv) {
    Instance *i = (Instance *)c; size_t k;
    if (nv != n) return fmi3Error;
    if (i->before_exit) refresh(i);
    for (k = 0; k < n; k++) { int x; if (signal_get_integer(i->model, vr[k], &x)) return fmi3Error; v[k] = x; }
    return fmi3OK;
}
fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 v[], size_t nv) {
    Instance *i = (Instance *)c; size_t k;
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) if (signal_set_integer(i->model, vr[k], (int)v[k])) return fmi3Error;
    if (i->before_exit) i->stale = 1;
    return fmi3OK;
}
fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3String v[], size_t nv) {
    Instance *i = (Instance *)c; size_t k;
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) if (signal_get_string(i->model, vr[k], &v[k])) return fmi3Error;
    return fmi3OK;
}
fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3String v[], size_t nv) {
    Instance *i = (Instance *)c; size_t k;
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) if (signal_set_string(i->model, vr[k], v[k] ? v[k] : "")) return fmi3Error;
    if (i->before_exit) i->stale = 1;
    return fmi3OK;
}
#define NO_VARS(T, N) \
fmi3Status fmi3Get##N(fmi3Instance c, const fmi3ValueReference vr[], size_t n, T v[], size_t nv) \
    { return n ? fmi3Error : fmi3OK; } \
fmi3Status fmi3Set##N(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const T v[], size_t nv) \
    { return n ? fmi3Error : fmi3OK; }
NO_VARS(fmi3Float32, Float32)
NO_VARS(fmi3Int8, Int8)
NO_VARS(fmi3UInt8, UInt8)
NO_VARS(fmi3Int16, Int16)
NO_VARS(fmi3UInt16, UInt16)
NO_VARS(fmi3UInt32, UInt32)
NO_VARS(fmi3Int64, Int64)
NO_VARS(fmi3UInt64, UInt64)
NO_VARS(fmi3Boolean, Boolean)
#include "fmi3_unused.inc"  /* the FMI 3.0 functions this FMU does not support: one text shared by the native FMUs */
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noPrior,
                      fmi3Boolean *eventNeeded, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *lastTime) {
    Instance *i = (Instance *)c;
    *eventNeeded = fmi3False;
    *terminate = fmi3False;
    *early = fmi3False;
    if (i->failed) {
        char buf[600];
        snprintf(buf, sizeof buf, "cannot step after an error: %s", i->fault);
        log_error(i, buf);
        *lastTime = i->time;
        return fmi3Discard;
    }
    if (signal_step(i->model, t, h, i->fault, sizeof i->fault)) {
        i->failed = 1;
        log_error(i, i->fault);
        *lastTime = i->time;
        return fmi3Discard;
    }
    i->time = t + h;
    *lastTime = i->time;
    return fmi3OK;
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t) { return fmi3Error; }
