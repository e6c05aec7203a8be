/* The native signal FMUs (trajectory, sensor): what one model gives the FMI 2.0 glue of native_signals_fmi2.c.
 *
 * A model keeps its variables by value reference; the glue keeps the FMI state (initialisation mode,
 * the initial outputs recomputed after a set, as the Python FMUs' InitialOutputsMixin does, logging).
 * Functions returning int return 0 on success; on a fault they write one line into msg.
 */
#ifndef WORKBENCH_NATIVE_SIGNALS_H
#define WORKBENCH_NATIVE_SIGNALS_H

#include <stddef.h>

typedef struct SignalModel SignalModel;

/* the GUID of this FMU (generated with its model description) */
extern const char SIGNAL_GUID[];

SignalModel *signal_new(const char *resource_dir);
void signal_free(SignalModel *m);
void signal_reset(SignalModel *m);
void signal_setup(SignalModel *m, double start_time);
int signal_get_real(SignalModel *m, unsigned int vr, double *v);
int signal_set_real(SignalModel *m, unsigned int vr, double v);
int signal_get_integer(SignalModel *m, unsigned int vr, int *v);
int signal_set_integer(SignalModel *m, unsigned int vr, int v);
int signal_get_string(SignalModel *m, unsigned int vr, const char **v);
int signal_set_string(SignalModel *m, unsigned int vr, const char *v);
/* the outputs at the start time from the values set now (initialisation mode) */
int signal_initial_outputs(SignalModel *m, char *msg, size_t n);
/* one communication step from t to t + h */
int signal_step(SignalModel *m, double t, double h, char *msg, size_t n);

#endif
