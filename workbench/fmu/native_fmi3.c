/* The native controller FMU's FMI 3.0 co-simulation API over the core's Model (native_controller.c).

   Hand-written C, the last part of the one source file workbench/fmu/native_build.py generates. */
/* -- FMI 3.0 co-simulation ------------------------------------------------------------------------ */
static void send_log(Model *m, const char *message) {
    fmi3LogMessageCallback log = (fmi3LogMessageCallback)m->cb;
    if (log) log(m->env, fmi3Error, "logStatusError", message);
}
const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    ((Model *)c)->logging = on; return fmi3OK;
}
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback log) { return NULL; }
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference req[],
                                         size_t nReq, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    if (token == NULL || strcmp(token, GUID) != 0) {
        if (log) log(env, fmi3Error, "logStatusError", "wrong instantiation token");
        return NULL;
    }
    return model_new(name, (const void *)log, env, loggingOn);
}
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String res,
                                               fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback clock, fmi3LockPreemptionCallback lock,
                                               fmi3UnlockPreemptionCallback unlock) { return NULL; }
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean stopDef, fmi3Float64 t1) { ((Model *)c)->time = t0; return fmi3OK; }
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { return model_exit_initialisation((Model *)c) ? fmi3Error : fmi3OK; }
fmi3Status fmi3EnterEventMode(fmi3Instance c) { return fmi3Error; }
fmi3Status fmi3Terminate(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { model_reset((Model *)c); return fmi3OK; }

#define VR_TIME (NR + 2)  /* the independent variable */
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    size_t i;
    if (nv != n) return fmi3Error;
    for (i = 0; i < n; i++) {
        if (vr[i] == VR_TIME) v[i] = ((Model *)c)->time;
        else if (model_get_reals((Model *)c, &vr[i], 1, &v[i])) return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    return model_set_reals((Model *)c, vr, n, v) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3String v[], size_t nv) {
    if (nv != n) return fmi3Error;
    return model_get_strings((Model *)c, vr, n, v) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3String v[], size_t nv) {
    if (nv != n) return fmi3Error;
    return model_set_strings((Model *)c, vr, n, v) ? fmi3Error : fmi3OK;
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
NO_VARS(fmi3Int32, Int32)
NO_VARS(fmi3UInt32, UInt32)
NO_VARS(fmi3Int64, Int64)
NO_VARS(fmi3UInt64, UInt64)
NO_VARS(fmi3Boolean, Boolean)
#include "fmi3_unused.inc"  /* the FMI 3.0 functions this FMU does not support: one text shared by the native FMUs */
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noPrior,
                      fmi3Boolean *eventNeeded, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *lastTime) {
    Model *m = (Model *)c;
    int failed = model_step(m, t, h);
    *eventNeeded = fmi3False;
    *terminate = fmi3False;
    *early = fmi3False;
    *lastTime = m->time;
    return failed ? fmi3Discard : fmi3OK;
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t) { return fmi3Error; }
