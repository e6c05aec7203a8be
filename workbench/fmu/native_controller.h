/* The native controller FMU's fixed declarations: the value references, the Model, the logger's prototype.

   Hand-written C; workbench/fmu/native_build.py builds one source file of the generated controller from, in this
   order: N_MODEL and N_VARIANTS and the FMI API's header (generated), this header, the generated constants,
   forward kinematics and control laws, native_controller.c (the core) and native_fmi2.c or native_fmi3.c
   (the FMI API). N_MODEL (the model's parameters) and N_VARIANTS must be defined before it. */
#ifndef WORKBENCH_NATIVE_CONTROLLER_H
#define WORKBENCH_NATIVE_CONTROLLER_H
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* value references (the interface of workbench.fmu.controller_interface.controller_interface): Real 0..14 inputs
   q, dq, qd, dqd, ddqd; 15..17 tau; 18.. Kp1..3, Kd1..3, lb, lm, lr, stroke_min, stroke_max, gravity,
   smoothing_velocity, the model's values; then String variant, friction_compensation */
#define N_IN 15
#define N_OUT 3
#define N_PAR (13 + N_MODEL)
#define NR (N_IN + N_OUT + N_PAR)
#define VR_OUT N_IN
#define VR_PAR (N_IN + N_OUT)
#define P_GEOM (VR_PAR + 6)
#define P_EPS (VR_PAR + 12)
#define P_MODEL (VR_PAR + 13)
#define VR_VARIANT NR
#define VR_FRICTION (NR + 1)
#define LAW_P (N_IN + 10)

static const char *const VARIANT_NAMES[3] = {"pd", "pdplus", "computed_torque"};
static const char *const GEOMETRY_NAMES[6] = {"lb", "lm", "lr", "stroke_min", "stroke_max", "gravity"};
typedef struct {
    double r[NR];
    double phi[3];
    double time;
    const void *cb;    /* the importer's callbacks (FMI 2: fmi2CallbackFunctions; FMI 3: the log function) */
    void *env;         /* FMI 3: the instance environment */
    char name[128];
    int logging;
    int initialising;  /* from instantiation to the end of initialisation: tau follows every set */
    int stale;         /* a value was set since tau was last computed in initialisation mode */
    int quiet;         /* no log messages (tentative evaluations in initialisation mode) */
    int failed;        /* a step failed: every later step is refused */
    char failure[512];
    int variant;       /* index into VARIANT_NAMES; -1: a value it does not know (refused at initialisation) */
    int friction;      /* 1: the model's friction columns, 0: none; -1: unknown */
    char variant_text[64], friction_text[64];
} Model;

static void send_log(Model *m, const char *message);  /* the API's logger, status error, category logStatusError */

#endif
