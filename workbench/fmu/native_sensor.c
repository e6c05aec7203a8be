/* The native sensor FMU: seeded Gaussian noise and encoder quantisation, bit for bit the Python sensor FMU.
 *
 * The Python FMU (workbench/fmu/sensor_slave.py) draws its noise from numpy's
 * Generator(PCG64(seed)).standard_normal. The same stream here: numpy's SeedSequence (the seed's
 * entropy hashed into the generator's state, written after numpy's documented algorithm), the PCG64
 * generator (128-bit LCG, XSL-RR output), and numpy's own normal sampler random_standard_normal (the
 * ziggurat), linked from the static library numpy ships for this purpose (numpy/random/lib/libnpyrandom.a),
 * so the normal variates are numpy's by construction. The measurement is the Python FMU's:
 * y = u + sigma * n, then res * round_half_even(y / res) when res > 0.
 *
 * sensor_generated.h (workbench/fmu/native_signals.py) holds the value references of the Python FMU's
 * model description and the GUID.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "numpy/random/bitgen.h"

/* numpy's normal sampler (numpy/random/include/distributions.h declares it, but that header needs
   Python's; libnpyrandom.a defines it) */
extern double random_standard_normal(bitgen_t *bitgen_state);

#include "native_signals.h"
#include "sensor_generated.h"

/* -- numpy's SeedSequence for a non-negative integer entropy, pool of 4 words ------------------- */
#define SS_POOL 4
#define SS_INIT_A 0x43b0d7e5u
#define SS_MULT_A 0x931e8875u
#define SS_INIT_B 0x8b51f9ddu
#define SS_MULT_B 0x58f38dedu
#define SS_MIX_L 0xca01f9ddu
#define SS_MIX_R 0x4973f715u
#define SS_XSHIFT 16

static uint32_t hashmix(uint32_t value, uint32_t *hash_const) {
    value ^= *hash_const;
    *hash_const *= SS_MULT_A;
    value *= *hash_const;
    value ^= value >> SS_XSHIFT;
    return value;
}

static uint32_t mix(uint32_t x, uint32_t y) {
    uint32_t r = SS_MIX_L * x - SS_MIX_R * y;
    r ^= r >> SS_XSHIFT;
    return r;
}

/* the 4 uint64 words of SeedSequence(seed).generate_state(4, uint64) */
static void seed_sequence_state(uint64_t seed, uint64_t out[4]) {
    uint32_t entropy[2], pool[SS_POOL], hc = SS_INIT_A, words[8];
    int n = 0, i, j;
    entropy[n++] = (uint32_t)(seed & 0xffffffffu);
    if (seed >> 32) entropy[n++] = (uint32_t)(seed >> 32);
    for (i = 0; i < SS_POOL; i++) pool[i] = hashmix(i < n ? entropy[i] : 0u, &hc);
    for (i = 0; i < SS_POOL; i++)
        for (j = 0; j < SS_POOL; j++)
            if (i != j) pool[j] = mix(pool[j], hashmix(pool[i], &hc));
    for (i = SS_POOL; i < n; i++)
        for (j = 0; j < SS_POOL; j++) pool[j] = mix(pool[j], hashmix(entropy[i], &hc));
    hc = SS_INIT_B;
    for (i = 0; i < 8; i++) {
        uint32_t v = pool[i % SS_POOL];
        v ^= hc;
        hc *= SS_MULT_B;
        v *= hc;
        v ^= v >> SS_XSHIFT;
        words[i] = v;
    }
    for (i = 0; i < 4; i++) out[i] = (uint64_t)words[2 * i] | ((uint64_t)words[2 * i + 1] << 32);
}

/* -- PCG64 (numpy.random.PCG64): 128-bit LCG, XSL-RR output ---------------------------------------- */
typedef unsigned __int128 u128;
typedef struct { u128 state, inc; int has_uint32; uint32_t uinteger; } Pcg64;

static const u128 PCG_MULT = ((u128)2549297995355413924ULL << 64) | 4865540595714422341ULL;

static void pcg_step(Pcg64 *g) { g->state = g->state * PCG_MULT + g->inc; }

static void pcg_seed(Pcg64 *g, uint64_t seed) {
    uint64_t s[4];
    seed_sequence_state(seed, s);
    g->state = 0;
    g->inc = ((((u128)s[2] << 64) | s[3]) << 1) | 1u;
    pcg_step(g);
    g->state += ((u128)s[0] << 64) | s[1];
    pcg_step(g);
    g->has_uint32 = 0;
}

static uint64_t pcg_next64(void *st) {
    Pcg64 *g = (Pcg64 *)st;
    uint64_t x;
    unsigned rot;
    pcg_step(g);
    x = (uint64_t)(g->state >> 64) ^ (uint64_t)g->state;
    rot = (unsigned)(g->state >> 122);
    return (x >> rot) | (x << ((-rot) & 63));
}

static uint32_t pcg_next32(void *st) {
    Pcg64 *g = (Pcg64 *)st;
    uint64_t v;
    if (g->has_uint32) { g->has_uint32 = 0; return g->uinteger; }
    v = pcg_next64(st);
    g->has_uint32 = 1;
    g->uinteger = (uint32_t)(v >> 32);
    return (uint32_t)(v & 0xffffffffu);
}

static double pcg_next_double(void *st) { return (double)(pcg_next64(st) >> 11) * (1.0 / 9007199254740992.0); }

/* -- the sensor ------------------------------------------------------------------------------------ */
struct SignalModel {
    double u[N_CH], y[N_CH], sigma[N_CH], res[N_CH];
    int seed;
    int seeded;
    Pcg64 pcg;
    bitgen_t bitgen;
};

SignalModel *signal_new(const char *resource_dir) {
    SignalModel *m = (SignalModel *)calloc(1, sizeof(SignalModel));
    if (!m) return NULL;
    m->bitgen.state = &m->pcg;
    m->bitgen.next_uint64 = pcg_next64;
    m->bitgen.next_uint32 = pcg_next32;
    m->bitgen.next_double = pcg_next_double;
    m->bitgen.next_raw = pcg_next64;
    signal_reset(m);
    return m;
}

void signal_free(SignalModel *m) { free(m); }

void signal_reset(SignalModel *m) {
    int k;
    for (k = 0; k < N_CH; k++) m->u[k] = m->y[k] = m->sigma[k] = m->res[k] = 0.0;
    m->seed = 0;
    m->seeded = 0;
}

void signal_setup(SignalModel *m, double start_time) {}

static double *real_slot(SignalModel *m, unsigned int vr, int *settable) {
    int k;
    for (k = 0; k < N_CH; k++) {
        if (VR_U[k] == vr) { *settable = 1; return &m->u[k]; }
        if (VR_Y[k] == vr) { *settable = 0; return &m->y[k]; }
        if (VR_SIGMA[k] == vr) { *settable = 1; return &m->sigma[k]; }
        if (VR_RES[k] == vr) { *settable = 1; return &m->res[k]; }
    }
    return NULL;
}

int signal_get_real(SignalModel *m, unsigned int vr, double *v) {
    int settable;
    double *p = real_slot(m, vr, &settable);
    if (!p) return 1;
    *v = *p;
    return 0;
}

int signal_set_real(SignalModel *m, unsigned int vr, double v) {
    int settable;
    double *p = real_slot(m, vr, &settable);
    if (!p || !settable) return 1;
    *p = v;
    return 0;
}

int signal_get_integer(SignalModel *m, unsigned int vr, int *v) {
    if (vr != VR_SEED) return 1;
    *v = m->seed;
    return 0;
}

int signal_set_integer(SignalModel *m, unsigned int vr, int v) {
    if (vr != VR_SEED) return 1;
    m->seed = v;
    return 0;
}

int signal_get_string(SignalModel *m, unsigned int vr, const char **v) { return 1; }
int signal_set_string(SignalModel *m, unsigned int vr, const char *v) { return 1; }

static int measure(SignalModel *m, char *msg, size_t n) {
    double noise[N_CH];
    int k;
    if (!m->seeded) {
        if (m->seed < 0) { snprintf(msg, n, "seed: a non-negative integer, got %d", m->seed); return 1; }
        pcg_seed(&m->pcg, (uint64_t)m->seed);
        m->seeded = 1;
    }
    for (k = 0; k < N_CH; k++) noise[k] = random_standard_normal(&m->bitgen);
    for (k = 0; k < N_CH; k++) {
        double value = m->u[k] + m->sigma[k] * noise[k];
        if (m->res[k] > 0.0) value = m->res[k] * nearbyint(value / m->res[k]);
        m->y[k] = value;
    }
    return 0;
}

/* the first sample of the seed, every time (as the Python FMU) */
int signal_initial_outputs(SignalModel *m, char *msg, size_t n) {
    m->seeded = 0;
    return measure(m, msg, n);
}

int signal_step(SignalModel *m, double t, double h, char *msg, size_t n) { return measure(m, msg, n); }
