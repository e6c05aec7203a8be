/* A plain C host for native controller FMUs (workbench/fmu/c_host.py compiles it): no Python in the process. */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2FunctionTypes.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String cat, fmi2String msg, ...) {
    va_list ap;
    va_start(ap, msg);
    fprintf(stderr, "[%s] ", name);
    vfprintf(stderr, msg, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

#define LOAD(T, N) T *N = (T *)dlsym(lib, #N); if (!N) { fprintf(stderr, "missing %s\n", #N); return 2; }

int main(int argc, char **argv) {
    if (argc < 6) { fprintf(stderr, "usage: host LIB GUID RESOURCES INPUTS OUTPUTS [REPEAT]\n"); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    LOAD(fmi2InstantiateTYPE, fmi2Instantiate)
    LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
    LOAD(fmi2SetRealTYPE, fmi2SetReal)
    LOAD(fmi2GetRealTYPE, fmi2GetReal)
    LOAD(fmi2DoStepTYPE, fmi2DoStep)
    LOAD(fmi2TerminateTYPE, fmi2Terminate)
    LOAD(fmi2FreeInstanceTYPE, fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("native", fmi2CoSimulation, argv[2], argv[3], &cb, fmi2False, fmi2False);
    if (!c) { fprintf(stderr, "instantiate failed\n"); return 3; }
    if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK) return 3;
    if (fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK) return 3;
    FILE *in = fopen(argv[4], "r"), *out = fopen(argv[5], "w");
    if (!in || !out) { fprintf(stderr, "cannot open the input or output file\n"); return 2; }
    int repeat = argc > 6 ? atoi(argv[6]) : 1;
    size_t cap = 1024, n = 0;
    double *u = malloc(cap * 15 * sizeof(double));
    while (1) {
        double row[15];
        int k, got = 0;
        for (k = 0; k < 15; k++) got += fscanf(in, " %lf ,", &row[k]);
        if (got != 15) break;
        if (n == cap) { cap *= 2; u = realloc(u, cap * 15 * sizeof(double)); }
        for (k = 0; k < 15; k++) u[n * 15 + k] = row[k];
        n++;
    }
    fmi2ValueReference vin[15], vout[3] = {15, 16, 17};
    int k;
    for (k = 0; k < 15; k++) vin[k] = (fmi2ValueReference)k;
    double tau[3];
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (int r = 0; r < repeat; r++) {
        for (size_t i = 0; i < n; i++) {
            fmi2SetReal(c, vin, 15, u + i * 15);
            if (fmi2DoStep(c, i * 1e-3, 1e-3, fmi2True) != fmi2OK) { fprintf(stderr, "doStep failed at row %zu\n", i); return 4; }
            fmi2GetReal(c, vout, 3, tau);
            if (r == 0) fprintf(out, "%.17g,%.17g,%.17g\n", tau[0], tau[1], tau[2]);
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double us = ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / 1e3 / (double)(n * repeat);
    printf("us_per_step %.4f\n", us);
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    fclose(in);
    fclose(out);
    return 0;
}
