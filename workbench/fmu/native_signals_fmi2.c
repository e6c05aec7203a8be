/* FMI 2.0 co-simulation entry points of the native signal FMUs, over the model interface of native_signals.h.
 *
 * The initialisation follows the Python FMUs (workbench/fmu/structure.py, InitialOutputsMixin): until
 * fmi2ExitInitializationMode a get after any set recomputes the initial outputs (a fault is kept, not
 * reported); the exit recomputes them once more and reports a kept fault (fmi2Error, logged under
 * logStatusError). A fault in a step is logged and the step returns fmi2Discard, and so does every
 * later step. No physics here.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "native_signals.h"

typedef struct {
    SignalModel *model;
    const fmi2CallbackFunctions *cb;
    char name[128];
    int before_exit;  /* until the end of initialisation: outputs follow every set */
    int stale;        /* a value was set since the initial outputs were computed */
    int initial_fault;
    int failed;       /* a step failed: every later step is refused */
    double time;
    char fault[512];
} Instance;

static void log_error(Instance *c, const char *message) {
    if (c->cb && c->cb->logger) c->cb->logger(c->cb->componentEnvironment, c->name, fmi2Error, "logStatusError", "%s", message);
}

static void refresh(Instance *c) {
    if (!c->stale) return;
    c->initial_fault = signal_initial_outputs(c->model, c->fault, sizeof c->fault);
    c->stale = 0;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return fmi2OK; }

/* the folder of a file: URI (fmuResourceLocation), or NULL */
static char *resource_dir(fmi2String location) {
    const char *p;
    char *out;
    size_t i, k = 0;
    if (!location || strncmp(location, "file:", 5) != 0) return NULL;
    p = location + 5;
    if (strncmp(p, "///", 3) == 0) p += 2;
    else if (strncmp(p, "//localhost/", 12) == 0) p += 11;
    out = (char *)malloc(strlen(p) + 1);
    if (!out) return NULL;
    for (i = 0; p[i]; i++) {
        if (p[i] == '%' && p[i + 1] && p[i + 2]) {
            char hex[3] = {p[i + 1], p[i + 2], 0};
            out[k++] = (char)strtol(hex, NULL, 16);
            i += 2;
        } else out[k++] = p[i];
    }
    out[k] = 0;
    return out;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    Instance *c;
    char *dir;
    if (type != fmi2CoSimulation) return NULL;
    if (guid == NULL || strcmp(guid, SIGNAL_GUID) != 0) {
        if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError", "wrong GUID %s", guid ? guid : "(null)");
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    dir = resource_dir(location);
    c->model = signal_new(dir);
    free(dir);
    if (!c->model) { free(c); return NULL; }
    c->cb = cb;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "signal");
    c->before_exit = c->stale = 1;
    return c;
}
void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    signal_free(((Instance *)c)->model);
    free(c);
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0, fmi2Boolean stopDef, fmi2Real t1) {
    Instance *i = (Instance *)c;
    i->time = t0;
    signal_setup(i->model, t0);
    i->stale = 1;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *i = (Instance *)c;
    i->stale = 1;
    refresh(i);
    i->before_exit = 0;
    if (i->initial_fault) { log_error(i, i->fault); return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Instance *i = (Instance *)c;
    signal_reset(i->model);
    i->before_exit = i->stale = 1;
    i->failed = i->initial_fault = 0;
    return fmi2OK;
}

#define GETTER(T, N, F) \
fmi2Status fmi2Get##N(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) { \
    Instance *i = (Instance *)c; size_t k; \
    if (i->before_exit) refresh(i); \
    for (k = 0; k < n; k++) if (F(i->model, vr[k], &v[k])) return fmi2Error; \
    return fmi2OK; }
#define SETTER(T, N, F) \
fmi2Status fmi2Set##N(fmi2Component c, const fmi2ValueReference vr[], size_t n, const T v[]) { \
    Instance *i = (Instance *)c; size_t k; \
    for (k = 0; k < n; k++) if (F(i->model, vr[k], v[k])) return fmi2Error; \
    if (i->before_exit) i->stale = 1; \
    return fmi2OK; }

static int get_integer(SignalModel *m, unsigned int vr, fmi2Integer *v) { int x; int r = signal_get_integer(m, vr, &x); *v = x; return r; }
static int set_integer(SignalModel *m, unsigned int vr, fmi2Integer v) { return signal_set_integer(m, vr, (int)v); }
static int get_string(SignalModel *m, unsigned int vr, fmi2String *v) { return signal_get_string(m, vr, v); }
static int set_string(SignalModel *m, unsigned int vr, fmi2String v) { return signal_set_string(m, vr, v ? v : ""); }
static int no_boolean_get(SignalModel *m, unsigned int vr, fmi2Boolean *v) { return 1; }
static int no_boolean_set(SignalModel *m, unsigned int vr, fmi2Boolean v) { return 1; }

GETTER(fmi2Real, Real, signal_get_real)
SETTER(fmi2Real, Real, signal_set_real)
GETTER(fmi2Integer, Integer, get_integer)
SETTER(fmi2Integer, Integer, set_integer)
GETTER(fmi2Boolean, Boolean, no_boolean_get)
SETTER(fmi2Boolean, Boolean, no_boolean_set)
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    Instance *i = (Instance *)c; size_t k;
    for (k = 0; k < n; k++) if (get_string(i->model, vr[k], &v[k])) return fmi2Error;
    return fmi2OK;
}
SETTER(fmi2String, String, set_string)

#include "fmi2_unused.inc"  /* the FMI 2.0 functions this FMU does not support: one text shared by the native FMUs */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior) {
    Instance *i = (Instance *)c;
    if (i->failed) {
        char buf[600];
        snprintf(buf, sizeof buf, "cannot step after an error: %s", i->fault);
        log_error(i, buf);
        return fmi2Discard;
    }
    if (signal_step(i->model, t, h, i->fault, sizeof i->fault)) { i->failed = 1; log_error(i, i->fault); return fmi2Discard; }
    i->time = t + h;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s == fmi2LastSuccessfulTime) { *v = ((Instance *)c)->time; return fmi2OK; }
    return fmi2Error;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { return fmi2Error; }
