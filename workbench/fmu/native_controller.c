/* The native controller FMU's core: the Model's operations over the generated kinematics and laws (no FMI).

   Hand-written C, part of the one source file workbench/fmu/native_build.py generates (see native_controller.h):
   it uses the generated constants GEOMETRY, FRICTION_COLUMN, DEFAULT_VARIANT, DEFAULT_FRICTION, START,
   GUID, PHI_HOME, STROKE_LO and STROKE_HI, the function fk and the functions law_<variant>. */
static void log_error(Model *m, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (m->quiet) return;
    snprintf(m->failure, sizeof m->failure, "%s", buf);
    send_log(m, buf);
}

/* 0: converged; 1: a fault, logged */
static int forward_kinematics(Model *m, const double *q) {
    double in[6], out[4];
    int i;
    for (i = 0; i < 3; i++) {
        if (!(q[i] >= STROKE_LO - 1e-9 && q[i] <= STROKE_HI + 1e-9)) {
            log_error(m, "controller: forward kinematics: slider %d at q%d = %g m is outside the stroke [%g, %g] m",
                      i + 1, i + 1, q[i], STROKE_LO, STROKE_HI);
            return 1;
        }
    }
    in[0] = q[0]; in[1] = q[1]; in[2] = q[2]; in[3] = m->phi[0]; in[4] = m->phi[1]; in[5] = m->phi[2];
    fk(in, out);  /* from the last step's angles, else from the level pose */
    if (out[3] == 0.0) {
        log_error(m, "forward kinematics did not converge for q = [%g, %g, %g] m: outside the workspace", q[0], q[1], q[2]);
        return 1;
    }
    m->phi[0] = out[0]; m->phi[1] = out[1]; m->phi[2] = out[2];
    return 0;
}

/* the control law from the inputs held now; 0: done; 1: a fault, logged.
   The laws' inputs: u (15 inputs), Kp, Kd, smoothing_velocity, phi, the model's values */
static int control_step(Model *m) {
    const double *u = m->r;
    double in[LAW_P + N_MODEL + 1], out[3];
    int i;
    for (i = 0; i < N_IN; i++) {
        if (!isfinite(u[i])) { log_error(m, "controller: input %d is not finite", i); return 1; }
    }
    for (i = 0; i < N_IN; i++) in[i] = u[i];
    for (i = 0; i < 6; i++) in[N_IN + i] = m->r[VR_PAR + i];
    in[N_IN + 6] = m->r[P_EPS];
    if (m->variant <= 0 || N_MODEL == 0) {
        law_pd(in, out);
    } else {
        if (forward_kinematics(m, u) != 0) return 1;
        for (i = 0; i < 3; i++) in[N_IN + 7 + i] = m->phi[i];
        /* friction compensation off: the friction columns' values are 0 (their terms vanish) */
        for (i = 0; i < N_MODEL; i++) in[LAW_P + i] = (m->friction || !FRICTION_COLUMN[i]) ? m->r[P_MODEL + i] : 0.0;
        if (m->variant == 1) law_pdplus(in, out); else law_computed_torque(in, out);
    }
    for (i = 0; i < 3; i++) m->r[VR_OUT + i] = out[i];
    return 0;
}

static void model_reset(Model *m) {
    memcpy(m->r, START, sizeof START);
    m->phi[0] = m->phi[1] = m->phi[2] = PHI_HOME;
    m->initialising = m->stale = 1;
    m->failed = 0;
    m->variant = DEFAULT_VARIANT;
    m->friction = DEFAULT_FRICTION;
}

static Model *model_new(const char *name, const void *cb, void *env, int logging) {
    Model *m = (Model *)calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->cb = cb;
    m->env = env;
    m->logging = logging;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "controller");
    model_reset(m);
    return m;
}

static int initial_outputs(Model *m) {
    m->phi[0] = m->phi[1] = m->phi[2] = PHI_HOME;  /* forward kinematics from the home guess, every time */
    m->stale = 0;
    return control_step(m);
}

/* the end of initialisation: the parameters judged, tau from the inputs then; 0: ok, 1: a fault, logged */
static int model_exit_initialisation(Model *m) {
    int i;
    m->initialising = 0;
    if (m->variant < 0 || m->variant >= N_VARIANTS) {
        log_error(m, N_VARIANTS == 1 ? "variant: one of pd, got '%s'" : "variant: one of pd, pdplus, computed_torque, got '%s'",
                  m->variant_text);
        return 1;
    }
    if (m->friction < 0) {
        log_error(m, "friction_compensation: model or none, got '%s'", m->friction_text);
        return 1;
    }
    for (i = 0; i < 6; i++) {
        if (m->r[P_GEOM + i] != GEOMETRY[i]) {
            log_error(m, "controller: %s = %.17g differs from the geometry this native FMU was generated for "
                      "(%.17g): export it again for another geometry", GEOMETRY_NAMES[i], m->r[P_GEOM + i], GEOMETRY[i]);
            return 1;
        }
    }
    for (i = 0; i < 6; i++) {
        if (!(m->r[VR_PAR + i] > 0.0) || !isfinite(m->r[VR_PAR + i])) {
            log_error(m, "controller: %s%d must be a positive finite gain, got %g", i < 3 ? "Kp" : "Kd", i % 3 + 1, m->r[VR_PAR + i]);
            return 1;
        }
    }
    if (!(m->r[P_EPS] > 0.0)) { log_error(m, "controller: smoothing_velocity must be positive"); return 1; }
    return initial_outputs(m);
}

/* 0: ok; 1: a value reference that is no Real */
static int model_get_reals(Model *m, const unsigned int vr[], size_t n, double v[]) {
    size_t i;
    if (m->initialising && m->stale) {  /* tentative: judged at the end of initialisation */
        m->quiet = 1;
        initial_outputs(m);
        m->quiet = 0;
    }
    for (i = 0; i < n; i++) { if (vr[i] >= NR) return 1; v[i] = m->r[vr[i]]; }
    return 0;
}

/* 0: ok; 1: a value reference that is no settable Real */
static int model_set_reals(Model *m, const unsigned int vr[], size_t n, const double v[]) {
    size_t i;
    for (i = 0; i < n; i++) { if (vr[i] >= NR || (vr[i] >= VR_OUT && vr[i] < VR_PAR)) return 1; m->r[vr[i]] = v[i]; }
    m->stale = 1;
    return 0;
}

static int model_get_strings(Model *m, const unsigned int vr[], size_t n, const char *v[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] == VR_VARIANT) v[i] = m->variant >= 0 ? VARIANT_NAMES[m->variant] : m->variant_text;
        else if (vr[i] == VR_FRICTION) v[i] = m->friction < 0 ? m->friction_text : (m->friction ? "model" : "none");
        else return 1;
    }
    return 0;
}

static int model_set_strings(Model *m, const unsigned int vr[], size_t n, const char *const v[]) {
    size_t i;
    int k;
    for (i = 0; i < n; i++) {
        const char *text = v[i] ? v[i] : "";
        if (vr[i] == VR_VARIANT) {
            m->variant = -1;  /* judged at the end of initialisation, as the portable export does */
            for (k = 0; k < N_VARIANTS; k++) if (strcmp(text, VARIANT_NAMES[k]) == 0) m->variant = k;
            snprintf(m->variant_text, sizeof m->variant_text, "%s", text);
        } else if (vr[i] == VR_FRICTION) {
            m->friction = strcmp(text, "model") == 0 ? 1 : (strcmp(text, "none") == 0 ? 0 : -1);
            snprintf(m->friction_text, sizeof m->friction_text, "%s", text);
        } else return 1;
    }
    m->stale = 1;
    return 0;
}

/* one communication step: 0 done; 1 refused (this step's fault or an earlier one), logged */
static int model_step(Model *m, double t, double h) {
    if (m->failed) {
        char buf[600];
        snprintf(buf, sizeof buf, "controller: cannot step after an error: %s", m->failure);
        send_log(m, buf);
        return 1;
    }
    if (control_step(m) != 0) { m->failed = 1; return 1; }
    m->time = t + h;
    return 0;
}
