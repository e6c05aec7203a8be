/* The master's step loop in C: communication steps of FMI 2 co-simulation FMUs over one signal vector.
 *
 * workbench/cosim/native_sweep.py compiles this file and describes each FMU of a run to it: its
 * component, its fmi2SetReal / fmi2DoStep / fmi2GetReal, its inputs (value references, where their
 * sources lie in the signal vector y, gain and offset) and its outputs (value references, where in y
 * they go). wb_sweep_steps then does exactly what workbench/cosim/steps.py does in Python, call for
 * call and in the same order, for a range of steps, recording y every `every` steps, and stops at
 * the first call whose status is above fmi2Warning, saying which FMU, which call and which status:
 * the Python master then raises from there as its own step functions would.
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

static int wb_put(const wb_fmu *f, const double *y)
{
    size_t k;
    if (f->set_real == NULL)
        return 0;
    if (f->gain != NULL) {
        for (k = 0; k < f->n_in; k++)
            f->u[k] = y[f->in_index[k]] * f->gain[k] + f->offset[k];
    } else {
        for (k = 0; k < f->n_in; k++)
            f->u[k] = y[f->in_index[k]];
    }
    return f->set_real(f->component, f->in_vr, f->n_in, f->u);
}

static int wb_get(const wb_fmu *f)
{
    if (f->get_real == NULL)
        return 0;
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
 * Returns 0, or 1 when a call returned a status above fmi2Warning (progress says which). */
int wb_sweep_steps(int algorithm, int n_fmus, const wb_fmu *fmus, double start, double h, long first,
                   long last, double *y, long ny, double *rows, long every, wb_progress *progress)
{
    long i;
    int k, st;
    double t, t0;
    progress->fmu = -1;
    for (i = first; i < last; i++) {
        t = start + (double)i * h;
        if (algorithm == 0) {
            for (k = 0; k < n_fmus; k++) {
                const wb_fmu *f = &fmus[k];
                st = wb_put(f, y);
                if (st > WB_WARNING)
                    return wb_fail(progress, k, 0, st);
                t0 = wb_now();
                st = f->do_step(f->component, t, h, 1);
                progress->step_time += wb_now() - t0;
                if (st > WB_WARNING)
                    return wb_fail(progress, k, 1, st);
                st = wb_get(f);
                if (st > WB_WARNING)
                    return wb_fail(progress, k, 2, st);
            }
        } else {
            for (k = 0; k < n_fmus; k++) {
                st = wb_put(&fmus[k], y);
                if (st > WB_WARNING)
                    return wb_fail(progress, k, 0, st);
            }
            for (k = 0; k < n_fmus; k++) {
                const wb_fmu *f = &fmus[k];
                t0 = wb_now();
                st = f->do_step(f->component, t, h, 1);
                progress->step_time += wb_now() - t0;
                if (st > WB_WARNING)
                    return wb_fail(progress, k, 1, st);
            }
            for (k = 0; k < n_fmus; k++) {
                st = wb_get(&fmus[k]);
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
