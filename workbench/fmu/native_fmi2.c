/* The native controller FMU's FMI 2.0 co-simulation API over the core's Model (native_controller.c).

   Hand-written C, the last part of the one source file workbench/fmu/native_build.py generates. */
/* -- FMI 2.0 co-simulation ------------------------------------------------------------------------ */
static void send_log(Model *m, const char *message) {
    const fmi2CallbackFunctions *cb = (const fmi2CallbackFunctions *)m->cb;
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, m->name, fmi2Error, "logStatusError", "%s", message);
}
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    ((Model *)c)->logging = on; return fmi2OK;
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    if (type != fmi2CoSimulation) return NULL;
    if (guid == NULL || strcmp(guid, GUID) != 0) {
        if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError", "wrong GUID %s", guid ? guid : "(null)");
        return NULL;
    }
    return model_new(name, cb, NULL, logging);
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0, fmi2Boolean stopDef, fmi2Real t1) {
    ((Model *)c)->time = t0; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return model_exit_initialisation((Model *)c) ? fmi2Error : fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { model_reset((Model *)c); return fmi2OK; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    return model_get_reals((Model *)c, vr, n, v) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    return model_set_reals((Model *)c, vr, n, v) ? fmi2Error : fmi2OK;
}
#define NO_VARS(T, N) \
fmi2Status fmi2Get##N(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) { return n ? fmi2Error : fmi2OK; } \
fmi2Status fmi2Set##N(fmi2Component c, const fmi2ValueReference vr[], size_t n, const T v[]) { return n ? fmi2Error : fmi2OK; }
NO_VARS(fmi2Integer, Integer)
NO_VARS(fmi2Boolean, Boolean)
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    return model_get_strings((Model *)c, vr, n, v) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    return model_set_strings((Model *)c, vr, n, v) ? fmi2Error : fmi2OK;
}
#include "fmi2_unused.inc"  /* the FMI 2.0 functions this FMU does not support: one text shared by the native FMUs */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior) {
    return model_step((Model *)c, t, h) ? fmi2Discard : fmi2OK;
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
