/* The master's step loop in C: communication steps of FMI 2 co-simulation FMUs over one signal vector.
 *
 * workbench/cosim/native_sweep.py compiles this file and describes each FMU of a run to it: its
 * component, its fmi2SetReal / fmi2DoStep / fmi2GetReal, its inputs (value references, where their
 * sources lie in the signal vector y, gain and offset) and its outputs (value references, where in y
 * they go). wb_sweep_steps then does exactly what workbench/cosim/steps.py does in Python, call for
 * call and in the same order, for a range of steps, recording y every `every` steps, and stops at
 * the first call whose status is above fmi2Warning, saying which FMU, which call and which status:
 * the Python master then raises from there as its own step functions would. In an isolated run's
 * child it also writes the watch block before each call, as the Python loop's wrappers do.
 */

#define _POSIX_C_SOURCE 199309L

#include <stddef.h>
#include <string.h>
#include <time.h>

typedef int (*wb_set_real)(void *, const unsigned int *, size_t, const double *);
typedef int (*wb_get_real)(void *, const unsigned int *, size_t, double *);
typedef int (*wb_do_step)(void *, double, double, int);

typedef struct {
    void *component;
    wb_do_step do_step;
    wb_set_real set_real;        /* NULL: no real inputs */
    const unsigned int *in_vr;
    size_t n_in;
    const long *in_index;        /* sources in y */
    const double *gain;          /* NULL: unscaled */
    const double *offset;
    double *u;                   /* the input buffer the set sends */
    wb_get_real get_real;        /* NULL: nothing to read */
    const unsigned int *out_vr;
    size_t n_out;
    double *out;                 /* its slice of y */
} wb_fmu;

typedef struct {
    long done;                   /* communication steps completed */
    long filled;                 /* rows recorded */
    double step_time;            /* wall time inside doStep (s), added to */
    int fmu;                     /* the failing FMU, -1: none */
    int call;                    /* 0 set, 1 doStep, 2 get */
    int status;
} wb_progress;

#define WB_WARNING 1

static double wb_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* The isolated child's watch block (workbench/cosim/isolate.py): which call of which FMU runs now, at what
 * time, and a counter of calls; written before each call, as the Python loop's wrappers do. NULL: none. */
static void wb_mark(double *watch, const double *codes, int call, int k, double t)
{
    if (watch == NULL)
        return;
    watch[0] = codes[call];
    watch[1] = (double)k;
    if (call == 1)
        watch[2] = t;
    watch[5] += 1.0;
}

static int wb_put(const wb_fmu *f, const double *y, double *watch, const double *codes, int k)
{
    size_t i;
    if (f->set_real == NULL)
        return 0;
    if (f->gain != NULL) {
        for (i = 0; i < f->n_in; i++)
            f->u[i] = y[f->in_index[i]] * f->gain[i] + f->offset[i];
    } else {
        for (i = 0; i < f->n_in; i++)
            f->u[i] = y[f->in_index[i]];
    }
    wb_mark(watch, codes, 0, k, 0.0);
    return f->set_real(f->component, f->in_vr, f->n_in, f->u);
}

static int wb_step(const wb_fmu *f, double t, double h, double *watch, const double *codes, int k,
                   wb_progress *progress)
{
    int st;
    double t0;
    wb_mark(watch, codes, 1, k, t);
    t0 = wb_now();
    st = f->do_step(f->component, t, h, 1);
    progress->step_time += wb_now() - t0;
    return st;
}

static int wb_get(const wb_fmu *f, double *watch, const double *codes, int k)
{
    if (f->get_real == NULL)
        return 0;
    wb_mark(watch, codes, 2, k, 0.0);
    return f->get_real(f->component, f->out_vr, f->n_out, f->out);
}

static int wb_fail(wb_progress *p, int fmu, int call, int status)
{
    p->fmu = fmu;
    p->call = call;
    p->status = status;
    return 1;
}

/* Steps first .. last - 1 (step i goes from start + i h). algorithm 0: Gauss-Seidel, 1: Jacobi.
 * After each completed step, when (done % every) == 0, y (ny values) is copied to rows[filled].
 * watch: the watch block or NULL; codes: its codes of the set, the doStep and the get.
 * Returns 0, or 1 when a call returned a status above fmi2Warning (progress says which). */
int wb_sweep_steps(int algorithm, int n_fmus, const wb_fmu *fmus, double start, double h, long first,
                   long last, double *y, long ny, double *rows, long every, double *watch, const double *codes,
                   wb_progress *progress)
{
    long i;
    int k, st;
    double t;
    progress->fmu = -1;
    for (i = first; i < last; i++) {
        t = start + (double)i * h;
        if (algorithm == 0) {
            for (k = 0; k < n_fmus; k++) {
                const wb_fmu *f = &fmus[k];
                st = wb_put(f, y, watch, codes, k);
                if (st > WB_WARNING)
                    return wb_fail(progress, k, 0, st);
                st = wb_step(f, t, h, watch, codes, k, progress);
                if (st > WB_WARNING)
                    return wb_fail(progress, k, 1, st);
                st = wb_get(f, watch, codes, k);
                if (st > WB_WARNING)
                    return wb_fail(progress, k, 2, st);
            }
        } else {
            for (k = 0; k < n_fmus; k++) {
                st = wb_put(&fmus[k], y, watch, codes, k);
                if (st > WB_WARNING)
                    return wb_fail(progress, k, 0, st);
            }
            for (k = 0; k < n_fmus; k++) {
                st = wb_step(&fmus[k], t, h, watch, codes, k, progress);
                if (st > WB_WARNING)
                    return wb_fail(progress, k, 1, st);
            }
            for (k = 0; k < n_fmus; k++) {
                st = wb_get(&fmus[k], watch, codes, k);
                if (st > WB_WARNING)
                    return wb_fail(progress, k, 2, st);
            }
        }
        progress->done = i + 1;
        if (progress->done % every == 0) {
            memcpy(rows + progress->filled * ny, y, (size_t)ny * sizeof(double));
            progress->filled += 1;
        }
    }
    return 0;
}
