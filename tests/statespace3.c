/* StateSpace3: an FMI 3.0 co-simulation test FMU with array variables, x' = A x + B u, y = C x + D u.

   Sizes: m inputs, n states, r outputs, the structural parameters m, n, r (UInt64) that the Dimension elements
   of the model description refer to; their values, and the start values of A (n x n), B (n x m), C (r x n),
   D (r x m), x0 (n) and u (m), come from statespace3_config.h, which the test helper (statespace3.py) writes
   next to this file with the model description that matches it. Configuration mode is not supported: the
   sizes are those of the build.

   Each doStep integrates one explicit Euler step over the communication step h, x <- x + h (A x + B u), with
   the input held; y is evaluated when it is read. Arrays are serialized row major (FMI 3.0, 2.2.6), and a
   get or set over several value references takes their values one after the other.

   Value references: 0 time; 1 m, 2 n, 3 r (UInt64); 4 A, 5 B, 6 C, 7 D, 8 x0 (parameters); 9 u (input);
   10 y (output); 11 x (local state); 12 k (a scalar Float64 parameter that scales B u, start 1);
   13 y_sum (a scalar Float64 output, the sum of y). Float64 throughout but the sizes. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "statespace3_config.h"

enum { VR_TIME, VR_M, VR_N, VR_R, VR_A, VR_B, VR_C, VR_D, VR_X0, VR_U, VR_Y, VR_X, VR_K, VR_YSUM, N_VR };

typedef struct {
    double time;
    double A[SS_N * SS_N], B[SS_N * SS_M], C[SS_R * SS_N], D[SS_R * SS_M], x0[SS_N], u[SS_M], x[SS_N];
    double y[SS_R];
    double k, y_sum;
    int initialized;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Model;

static const double A_START[] = SS_A, B_START[] = SS_B, C_START[] = SS_C, D_START[] = SS_D;
static const double X0_START[] = SS_X0, U_START[] = SS_U0;

static void start_values(Model *m) {
    m->time = 0.0;
    memcpy(m->A, A_START, sizeof m->A);
    memcpy(m->B, B_START, sizeof m->B);
    memcpy(m->C, C_START, sizeof m->C);
    memcpy(m->D, D_START, sizeof m->D);
    memcpy(m->x0, X0_START, sizeof m->x0);
    memcpy(m->u, U_START, sizeof m->u);
    memcpy(m->x, X0_START, sizeof m->x);
    m->k = 1.0;
    m->initialized = 0;
}

static void outputs(Model *m) {
    for (int i = 0; i < SS_R; i++) {
        double s = 0.0;
        for (int j = 0; j < SS_N; j++) s += m->C[i * SS_N + j] * m->x[j];
        for (int j = 0; j < SS_M; j++) s += m->D[i * SS_M + j] * m->u[j];
        m->y[i] = s;
    }
}

/* Where the values of value reference vr are, and how many; NULL for an unknown one. */
static double *values_of(Model *m, fmi3ValueReference vr, size_t *count, int *settable) {
    *settable = 1;
    switch (vr) {
    case VR_TIME: *count = 1; *settable = 0; return &m->time;
    case VR_A: *count = SS_N * SS_N; return m->A;
    case VR_B: *count = SS_N * SS_M; return m->B;
    case VR_C: *count = SS_R * SS_N; return m->C;
    case VR_D: *count = SS_R * SS_M; return m->D;
    case VR_X0: *count = SS_N; return m->x0;
    case VR_U: *count = SS_M; return m->u;
    case VR_Y: *count = SS_R; *settable = 0; outputs(m); return m->y;
    case VR_X: *count = SS_N; *settable = 0; return m->x;
    case VR_K: *count = 1; return &m->k;
    case VR_YSUM:
        outputs(m);
        m->y_sum = 0.0;
        for (int i = 0; i < SS_R; i++) m->y_sum += m->y[i];
        *count = 1; *settable = 0; return &m->y_sum;
    default: return NULL;
    }
}

static fmi3Status fail(Model *m, const char *what) {
    if (m->log) m->log(m->env, fmi3Error, "logStatusError", what);
    return fmi3Error;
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
    ((Model *)c)->time = start;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Model *m = (Model *)c;
    memcpy(m->x, m->x0, sizeof m->x);
    m->initialized = 1;
    return fmi3OK;
}
fmi3Status fmi3EnterEventMode(fmi3Instance c) { return fmi3Error; }
fmi3Status fmi3Terminate(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { start_values((Model *)c); return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Model *m = (Model *)c;
    size_t at = 0;
    if (!m->initialized) memcpy(m->x, m->x0, sizeof m->x);  /* in initialization mode x follows x0 */
    for (size_t i = 0; i < n; i++) {
        size_t count;
        int settable;
        double *p = values_of(m, vr[i], &count, &settable);
        if (!p) return fail(m, "StateSpace3: fmi3GetFloat64: unknown value reference");
        if (at + count > nv) return fail(m, "StateSpace3: fmi3GetFloat64: nValues is smaller than the variables' sizes");
        memcpy(v + at, p, count * sizeof(double));
        at += count;
    }
    return at == nv ? fmi3OK : fail(m, "StateSpace3: fmi3GetFloat64: nValues is not the variables' total size");
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[],
                          size_t nv) {
    Model *m = (Model *)c;
    size_t at = 0;
    for (size_t i = 0; i < n; i++) {
        size_t count;
        int settable;
        double *p = values_of(m, vr[i], &count, &settable);
        if (!p || !settable) return fail(m, "StateSpace3: fmi3SetFloat64: not a settable value reference");
        if (at + count > nv) return fail(m, "StateSpace3: fmi3SetFloat64: nValues is smaller than the variables' sizes");
        memcpy(p, v + at, count * sizeof(double));
        at += count;
    }
    return at == nv ? fmi3OK : fail(m, "StateSpace3: fmi3SetFloat64: nValues is not the variables' total size");
}
fmi3Status fmi3GetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_M) v[i] = SS_M;
        else if (vr[i] == VR_N) v[i] = SS_N;
        else if (vr[i] == VR_R) v[i] = SS_R;
        else return fmi3Error;
    }
    return fmi3OK;
}
/* the structural parameters take only the sizes of the build (no configuration mode) */
fmi3Status fmi3SetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 v[],
                         size_t nv) {
    return n ? fail((Model *)c, "StateSpace3: the sizes m, n, r are fixed by the build") : fmi3OK;
}

#define NONE(T, N) \
fmi3Status fmi3Get##N(fmi3Instance c, const fmi3ValueReference vr[], size_t n, T v[], size_t nv) \
    { return n ? fmi3Error : fmi3OK; } \
fmi3Status fmi3Set##N(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const T v[], size_t nv) \
    { return n ? fmi3Error : fmi3OK; }
NONE(fmi3Float32, Float32)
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
    double dx[SS_N];
    *eventNeeded = fmi3False;
    *terminate = fmi3False;
    *early = fmi3False;
    for (int i = 0; i < SS_N; i++) {
        double s = 0.0, bu = 0.0;
        for (int j = 0; j < SS_N; j++) s += m->A[i * SS_N + j] * m->x[j];
        for (int j = 0; j < SS_M; j++) bu += m->B[i * SS_M + j] * m->u[j];
        dx[i] = s + m->k * bu;
    }
    for (int i = 0; i < SS_N; i++) m->x[i] += h * dx[i];
    m->time = t + h;
    *lastTime = t + h;
    return fmi3OK;
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t) { return fmi3Error; }
