/* The native trajectory FMU: the Fourier series of eq. (15) for one trajectory file, as generated C.
 *
 * trajectory_generated.h (written by workbench/fmu/native_signals.py) holds the series, rendered from
 * FourierTrajectory.program() (workbench/robot/trajectory.py), the one definition the Python trajectory
 * FMU compiles too; the value references of the Python FMU's model description; and the bytes of the
 * trajectory file the series was generated from. The parameter trajectory_file must name a file with
 * exactly those bytes (else the end of initialisation fails, naming the file): the FMU is generated per
 * trajectory, as the native controller is per model. An empty trajectory_file stands still at the home
 * pose, as the Python FMU does.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "native_signals.h"
#include "trajectory_generated.h"

struct SignalModel {
    double y[N_OUT];
    double t0;
    char file[4096];
    char *resources;
    int checked;  /* 1: file checked against SOURCE_TEXT and equal; 0: not yet */
};

SignalModel *signal_new(const char *resource_dir) {
    SignalModel *m = (SignalModel *)calloc(1, sizeof(SignalModel));
    if (!m) return NULL;
    if (resource_dir) {
        m->resources = (char *)malloc(strlen(resource_dir) + 1);
        if (m->resources) strcpy(m->resources, resource_dir);
    }
    signal_reset(m);
    return m;
}

void signal_free(SignalModel *m) {
    if (!m) return;
    free(m->resources);
    free(m);
}

void signal_reset(SignalModel *m) {
    int k;
    m->file[0] = 0;
    m->checked = 0;
    m->t0 = 0.0;
    for (k = 0; k < N_OUT; k++) m->y[k] = START[k];
}

void signal_setup(SignalModel *m, double start_time) { m->t0 = start_time; }

int signal_get_real(SignalModel *m, unsigned int vr, double *v) {
    int k;
    for (k = 0; k < N_OUT; k++) if (VR_OUT[k] == vr) { *v = m->y[k]; return 0; }
    return 1;
}
int signal_set_real(SignalModel *m, unsigned int vr, double v) { return 1; }
int signal_get_integer(SignalModel *m, unsigned int vr, int *v) { return 1; }
int signal_set_integer(SignalModel *m, unsigned int vr, int v) { return 1; }

int signal_get_string(SignalModel *m, unsigned int vr, const char **v) {
    if (vr != VR_FILE) return 1;
    *v = m->file;
    return 0;
}

int signal_set_string(SignalModel *m, unsigned int vr, const char *v) {
    if (vr != VR_FILE) return 1;
    if (strlen(v) >= sizeof m->file) return 1;
    strcpy(m->file, v);
    m->checked = 0;
    return 0;
}

/* the path opened for the parameter (workbench/fmu/files.py: resources first for a relative path) */
static void resolve(const SignalModel *m, const char *text, char *out, size_t n) {
    if (text[0] && text[0] != '/' && m->resources) {
        FILE *f;
        snprintf(out, n, "%s/%s", m->resources, text);
        f = fopen(out, "rb");
        if (f) { fclose(f); return; }
    }
    snprintf(out, n, "%s", text);
}

/* 0: the file has the bytes the series was generated from */
static int check_file(SignalModel *m, char *msg, size_t n) {
    char text[4096], path[8192];
    size_t a = 0, b = strlen(m->file), len = 0, got;
    unsigned char buf[4096];
    int same = 1;
    FILE *f;
    if (m->checked) return 0;
    while (a < b && (m->file[a] == ' ' || m->file[a] == '\t' || m->file[a] == '\n' || m->file[a] == '\r')) a++;
    while (b > a && (m->file[b - 1] == ' ' || m->file[b - 1] == '\t' || m->file[b - 1] == '\n' || m->file[b - 1] == '\r')) b--;
    memcpy(text, m->file + a, b - a);
    text[b - a] = 0;
    resolve(m, text, path, sizeof path);
    f = fopen(path, "rb");
    if (!f) { snprintf(msg, n, "trajectory_file: %s: a readable trajectory file", path); return 1; }
    while ((got = fread(buf, 1, sizeof buf, f)) > 0) {
        if (len + got > SOURCE_LEN || memcmp(buf, SOURCE_TEXT + len, got) != 0) same = 0;
        len += got;
        if (!same) break;
    }
    fclose(f);
    if (!same || len != SOURCE_LEN) {
        snprintf(msg, n, "trajectory_file: %s: the trajectory this native FMU was generated for (%s); "
                 "its content differs: generate the native trajectory FMU for this file", path, SOURCE_NAME);
        return 1;
    }
    m->checked = 1;
    return 0;
}

static int evaluate(SignalModel *m, double t, char *msg, size_t n) {
    int k;
    if (!m->file[0]) {
        for (k = 0; k < N_OUT; k++) m->y[k] = k < N_OUT / 3 ? HOME : 0.0;
        return 0;
    }
    if (check_file(m, msg, n)) return 1;
    series(&t, m->y);
    return 0;
}

int signal_initial_outputs(SignalModel *m, char *msg, size_t n) { return evaluate(m, m->t0, msg, n); }

int signal_step(SignalModel *m, double t, double h, char *msg, size_t n) { return evaluate(m, t + h, msg, n); }
