/* esn-fmu's ESN+FB controller as an FMU model (model.h), exported by esn_fmu.export, for NI inputs
 * and NO outputs of the plant (the paper's: one of each).
 *
 * The equations are esn_fmu.equations' and the step is esn_fmu.kernel.controller_step, written
 * again in C operation for operation (every fused multiply-add an explicit fma(), nothing
 * contracted by the compiler), so the exported controller gives esn-fmu's numbers; a test holds
 * the two together (tests/esn_fmu/test_export.py).
 *
 * One communication step is one controller step k:
 *   - outputs (model_outputs, on every get): the RLS update of step k and the readout u^f_k once
 *     per step (they do not depend on this step's inputs; the values of learning and
 *     forgetting_factor when the step's outputs are first read are the ones it uses), then the P-D
 *     law, the control law and the saturation from the inputs y_k, y^d_k as they are now (direct
 *     feedthrough);
 *   - model_do_step: the same with the inputs at the step, then the histories and both
 *     reservoirs advance for step k+1 (the ESN-C with the preview y^d_{k+1} .. y^d_{k+delta}).
 * The controller works in its normalised units; y, y_ref and the preview come in the plant's
 * units and u, u^f, u^b go out in them, through the run's scaling maps, one per element.
 * controller_layout.h (generated at export) gives the dimensions and where each element's
 * variable is in r[]: OFF_Y[j], OFF_Y_REF[j], OFF_PREVIEW[j] (delta values) per output j,
 * OFF_U[i], OFF_U_F[i], OFF_U_B[i] per input i.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "variables.h"
#include "controller_layout.h"
#include "sha256.h"

#ifdef __clang__
#pragma clang fp contract(off) /* every fused multiply-add is an fma() call, as in the kernel */
#endif

/* The step's hot loops, compiled twice where the compiler can (GCC on x86-64 Linux): for CPUs with
 * FMA instructions (fma() is then one instruction, the loops vectorised) and for any x86-64 (fma()
 * a library call: slower, the same rounding); the loader picks one.  Elsewhere: once, portable. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define HOT __attribute__((target_clones("fma", "default")))
#else
#define HOT
#endif

/* ---- the state in r[N_START ..]: scalars (S_*), the per-element values (E_*), then the arrays
 * (A_*), laid out in controller_layout.h, generated from esn_fmu.export's one table of them ---- */
#define R ESN_R
#define D ESN_DELTA
#define NI ESN_M
#define NO ESN_P

/* the resource: magic, 10 uint32 (version, r, delta, m, p, law, feedforward, feedback, learns, 0),
 * the saved scalars, the saved per-element values and arrays (float64, little-endian) */
static const char MAGIC[8] = {'E', 'S', 'N', 'C', 'T', 'R', 'L', '2'};
#define RESOURCE_SIZE (8 + 10 * 4 + 8 * (N_SAVED_SCALARS + N_SAVED))

typedef struct {
    unsigned char *resource;  /* the checked resource, kept for resets */
    double h[R], h2[R], px[R], em1[R];
    int64_t bits[R];
    double y_meas[NO], error[NO], change[NO], u_b[NI], u[NI], u_bar[NI], preview[NO * D];
} Scratch;

#define STORE(m) ((m)->r + N_START)

/* Step 0 of an instance whose plant starts at rest (the parameter start_at_rest): its histories
 * restart from the first measurement, as esn-fmu's do when a trained controller meets a plant at
 * rest. */
static int at_rest(ModelInstance *m) { return STORE(m)[S_FRESH] != 0.0 && m->r[OFF_start_at_rest] != 0.0; }

static int fail(ModelInstance *m, const char *message) {
    m->log(m, MODEL_ERROR, "logStatusError", message);
    return MODEL_ERROR;
}

/* ---- the equations (esn_fmu.equations), one seed ---- */

static const double INV_LN2 = 1.4426950408889634;
static const double LN2_HI = 6.93147180369123816490e-01;
static const double LN2_LO = 1.90821492927058770002e-10;

HOT static void tanh_inplace(double *h, double *em1, int64_t *bits, int n) {
    for (int i = 0; i < n; i++) {
        double y = 2.0 * fabs(h[i]);
        y = y > 40.0 ? 40.0 : y;
        if (y != y) { em1[i] = y; bits[i] = 0; continue; }  /* NaN stays NaN */
        double k = floor(fma(y, INV_LN2, 0.5));
        double r = fma(-k, LN2_LO, fma(-k, LN2_HI, y));
        double p = 1.0 / 6227020800.0;
        p = fma(p, r, 1.0 / 479001600.0);
        p = fma(p, r, 1.0 / 39916800.0);
        p = fma(p, r, 1.0 / 3628800.0);
        p = fma(p, r, 1.0 / 362880.0);
        p = fma(p, r, 1.0 / 40320.0);
        p = fma(p, r, 1.0 / 5040.0);
        p = fma(p, r, 1.0 / 720.0);
        p = fma(p, r, 1.0 / 120.0);
        p = fma(p, r, 1.0 / 24.0);
        p = fma(p, r, 1.0 / 6.0);
        p = fma(p, r, 0.5);
        em1[i] = fma(r * r, p, r);
        bits[i] = (int64_t)(((uint64_t)((int64_t)k + 1023)) << 52);
    }
    for (int i = 0; i < n; i++) {
        double two_n;
        memcpy(&two_n, &bits[i], sizeof two_n);
        double big = fma(two_n, em1[i], two_n - 1.0);
        h[i] = copysign(big / (big + 2.0), h[i]);
    }
}

/* out += A^T x, A (rows, m) row-major, four rows at a time */
HOT static void add_matvec_rows(const double *A, const double *x, double *out, int rows, int m) {
    int j = 0;
    while (j + 4 <= rows) {
        double x0 = x[j], x1 = x[j + 1], x2 = x[j + 2], x3 = x[j + 3];
        const double *a0 = A + (size_t)j * m, *a1 = a0 + m, *a2 = a1 + m, *a3 = a2 + m;
        for (int i = 0; i < m; i++) out[i] = fma(a3[i], x3, fma(a2[i], x2, fma(a1[i], x1, fma(a0[i], x0, out[i]))));
        j += 4;
    }
    while (j < rows) {
        double xj = x[j];
        const double *a = A + (size_t)j * m;
        for (int i = 0; i < m; i++) out[i] = fma(a[i], xj, out[i]);
        j += 1;
    }
}

HOT static void matvec_rows_pair(const double *A, const double *x, const double *y, double *ox, double *oy, int r) {
    for (int i = 0; i < r; i++) { ox[i] = 0.0; oy[i] = 0.0; }
    int j = 0;
    while (j + 4 <= r) {
        double x0 = x[j], x1 = x[j + 1], x2 = x[j + 2], x3 = x[j + 3];
        double y0 = y[j], y1 = y[j + 1], y2 = y[j + 2], y3 = y[j + 3];
        const double *a0 = A + (size_t)j * r, *a1 = a0 + r, *a2 = a1 + r, *a3 = a2 + r;
        for (int i = 0; i < r; i++) {
            ox[i] = fma(a3[i], x3, fma(a2[i], x2, fma(a1[i], x1, fma(a0[i], x0, ox[i]))));
            oy[i] = fma(a3[i], y3, fma(a2[i], y2, fma(a1[i], y1, fma(a0[i], y0, oy[i]))));
        }
        j += 4;
    }
    while (j < r) {
        const double *a = A + (size_t)j * r;
        for (int i = 0; i < r; i++) {
            ox[i] = fma(a[i], x[j], ox[i]);
            oy[i] = fma(a[i], y[j], oy[i]);
        }
        j += 1;
    }
}

/* x <- (1 - leak) x + leak tanh(h + W^in v), v a window of D per output, block after block */
HOT static void leaky_tanh(double *x, const double *W_inT, const double *v, double leak, double *h, double *em1,
                       int64_t *bits) {
    for (int b = 0; b < NO; b++) add_matvec_rows(W_inT + (size_t)b * D * R, v + b * D, h, D, R);
    tanh_inplace(h, em1, bits, R);
    double keep = 1.0 - leak;
    for (int i = 0; i < R; i++) x[i] = fma(leak, h[i], keep * x[i]);
}

HOT static double readout(const double *w, const double *x, int n) {
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    int i = 0;
    while (i + 4 <= n) {
        s0 = fma(w[i], x[i], s0);
        s1 = fma(w[i + 1], x[i + 1], s1);
        s2 = fma(w[i + 2], x[i + 2], s2);
        s3 = fma(w[i + 3], x[i + 3], s3);
        i += 4;
    }
    while (i < n) { s0 = fma(w[i], x[i], s0); i += 1; }
    return (s0 + s1) + (s2 + s3);
}

static const double RESCALE_BEYOND = 4294967296.0; /* 2^32 */

HOT static void settle_rls(double *P, double *q, double *p_scale) {
    double c = *p_scale;
    for (int j = 0; j < R; j++) {
        double qj = -q[j];
        for (int i = 0; i < R; i++) P[j * R + i] = c * fma(qj, q[i], P[j * R + i]);
    }
    for (int i = 0; i < R; i++) q[i] = 0.0;
    *p_scale = 1.0;
}

/* esn_fmu.equations.rls_gain: the part every readout row shares; P_{k-1} x into Px, P advanced;
 * returns s = x^T P_{k-1} x and 1 / (lambda + s) in *gain */
HOT static double rls_gain(double *P, double *q, double *p_scale, const double *x, double lam, double *Px,
                       double *gain) {
    double c = *p_scale;
    if (c > RESCALE_BEYOND || c < 1.0 / RESCALE_BEYOND) {
        settle_rls(P, q, p_scale);
        c = 1.0;
    }
    for (int i = 0; i < R; i++) Px[i] = 0.0;
    int j = 0;
    while (j + 4 <= R) {
        double x0 = x[j], x1 = x[j + 1], x2 = x[j + 2], x3 = x[j + 3];
        double q0 = -q[j], q1 = -q[j + 1], q2 = -q[j + 2], q3 = -q[j + 3];
        double *P0 = P + (size_t)j * R, *P1 = P0 + R, *P2 = P1 + R, *P3 = P2 + R;
        for (int i = 0; i < R; i++) {
            double qi = q[i];
            double p0 = fma(q0, qi, P0[i]);
            double p1 = fma(q1, qi, P1[i]);
            double p2 = fma(q2, qi, P2[i]);
            double p3 = fma(q3, qi, P3[i]);
            P0[i] = p0; P1[i] = p1; P2[i] = p2; P3[i] = p3;
            Px[i] = fma(p3, x3, fma(p2, x2, fma(p1, x1, fma(p0, x0, Px[i]))));
        }
        j += 4;
    }
    while (j < R) {
        double xj = x[j], qj = -q[j];
        double *Pj = P + (size_t)j * R;
        for (int i = 0; i < R; i++) {
            double p = fma(qj, q[i], Pj[i]);
            Pj[i] = p;
            Px[i] = fma(p, xj, Px[i]);
        }
        j += 1;
    }
    for (int i = 0; i < R; i++) Px[i] *= c;
    double s = readout(Px, x, R);
    *gain = 1.0 / (lam + s);
    double root = sqrt(*gain / c);
    for (int i = 0; i < R; i++) q[i] = Px[i] * root;
    *p_scale = c / lam;
    return s;
}

/* esn_fmu.equations.rls_correct: one readout row after rls_gain, w <- w - e gain P_{k-1} x */
HOT static void rls_correct(double *w, const double *x, double target, const double *Px, double gain) {
    double e = readout(w, x, R) - target;
    for (int i = 0; i < R; i++) w[i] = fma(-e, Px[i] * gain, w[i]);
}

static double saturation(double u, double u_min, double u_max) {
    if (u >= u_max) return u_max;
    if (u > u_min) return u;
    if (u <= u_min) return u_min;
    return u;
}

/* the control laws of esn_fmu.methods.LAWS, by code */
static double control_law(int law, double u_bar_prev, double u_f, double u_f_prev, double u_b) {
    if (law == 0) return u_bar_prev + u_f - u_f_prev + u_b;
    if (law == 1) return u_f;
    return u_bar_prev + u_b;
}

/* ---- the step ---- */

/* The part of step k that does not depend on its inputs: the RLS update and u^f_k (once).
 * Returns 0, or 1 for a forgetting factor outside (0, 1] (nothing is changed then). */
static int prepare(ModelInstance *m) {
    double *s = STORE(m);
    Scratch *scratch = (Scratch *)m->model_data;
    const double lam = m->r[OFF_forgetting_factor];
    if (s[S_PREPARED] != 0.0) return 0;
    if (!(lam > 0.0 && lam <= 1.0)) return 1;
    if (at_rest(m)) { /* a plant at rest: the histories restart (ControllerState.restart_loop) */
        memcpy(s + A_X_C, s + A_X_WASHED, R * sizeof(double));
        memcpy(s + A_X_L, s + A_X_WASHED, R * sizeof(double));
        for (int i = 0; i < NI; i++) {
            for (int t = 0; t < D; t++) s[A_U_WINDOW + i * D + t] = s[E_U_REST + i];
            s[E_U_F_PREV + i] = s[E_U_REST + i];
        }
    }
    s[S_S_RLS] = 0.0;
    if (s[S_LEARNS] != 0.0 && m->r[OFF_learning] != 0.0 && s[S_DIVERGED_AT] < 0.0) {
        double gain;
        s[S_S_RLS] = rls_gain(s + A_P, s + A_Q, s + S_P_SCALE, s + A_X_L, lam, scratch->px, &gain);
        for (int i = 0; i < NI; i++) /* one shared P, each input's row its own error */
            rls_correct(s + A_W + i * R, s + A_X_L, s[A_U_WINDOW + i * D], scratch->px, gain);
    }
    for (int i = 0; i < NI; i++)
        s[E_U_F + i] = s[S_FEEDFORWARD] != 0.0 ? readout(s + A_W + i * R, s + A_X_C, R) : 0.0;
    s[S_PREPARED] = 1.0;
    return 0;
}

/* esn_fmu.equations.paired: what input i's P-D law sees of the outputs' values */
static double paired(const double *G, int i, const double *values) {
    double acc = G[i * NO] * values[0];
    for (int j = 1; j < NO; j++) acc += G[i * NO + j] * values[j];
    return acc;
}

/* the measurements, the P-D law, the control law and the saturation of step k, from the inputs as
 * they are now, into the scratch's y_meas, u_b, u, u_bar */
static void apply_law(ModelInstance *m) {
    double *s = STORE(m);
    Scratch *w = (Scratch *)m->model_data;
    for (int j = 0; j < NO; j++) {
        double y_meas = s[E_OUT_SCALE + j] * m->r[OFF_Y[j]] + s[E_OUT_OFFSET + j];
        double y_meas_prev = at_rest(m) ? y_meas : s[A_Y_WINDOW + j * D + D - 1];
        double y_ref = s[E_OUT_SCALE + j] * m->r[OFF_Y_REF[j]] + s[E_OUT_OFFSET + j];
        w->y_meas[j] = y_meas;
        w->error[j] = y_ref - y_meas;
        w->change[j] = y_meas_prev - y_meas;
    }
    for (int i = 0; i < NI; i++) {
        double u_b = 0.0;
        if (s[S_FEEDBACK] != 0.0)
            u_b = m->r[OFF_k_p] * paired(s + E_G_P, i, w->error) + m->r[OFF_k_d] * paired(s + E_G_D, i, w->change);
        w->u_b[i] = u_b;
        w->u[i] = control_law((int)s[S_LAW], s[A_U_WINDOW + i * D + D - 1], s[E_U_F + i], s[E_U_F_PREV + i], u_b);
        w->u_bar[i] = saturation(w->u[i], s[E_U_MIN + i], s[E_U_MAX + i]);
    }
}

static void outputs_nan(ModelInstance *m) {
    for (int i = 0; i < NI; i++) m->r[OFF_U[i]] = m->r[OFF_U_F[i]] = m->r[OFF_U_B[i]] = NAN;
}

void model_outputs(ModelInstance *m) {
    double *s = STORE(m);
    if (!m->model_data) return;
    if (s[S_HOLD] != 0.0) { /* the reset's own call: the importer has not set the parameters yet */
        s[S_HOLD] = 0.0;
        return;
    }
    if (s[S_DIVERGED_AT] >= 0.0 || prepare(m) != 0) { /* doStep says why */
        outputs_nan(m);
        return;
    }
    apply_law(m);
    Scratch *w = (Scratch *)m->model_data;
    /* in the plant's units as esn-fmu logs them (LOG_UNITS): u and u^f inputs, u^b an increment */
    for (int i = 0; i < NI; i++) {
        m->r[OFF_U[i]] = s[E_IN_SCALE + i] * w->u_bar[i] + s[E_IN_OFFSET + i];
        m->r[OFF_U_F[i]] = s[E_IN_SCALE + i] * s[E_U_F + i] + s[E_IN_OFFSET + i];
        m->r[OFF_U_B[i]] = s[E_IN_SCALE + i] * w->u_b[i];
    }
}

int model_do_step(ModelInstance *m, double t, double h) {
    double *s = STORE(m);
    Scratch *scratch = (Scratch *)m->model_data;
    const double period = m->r[OFF_sample_period];
    (void)t;
    if (!(fabs(h - period) <= 1e-6 * period)) {
        char message[200];
        snprintf(message, sizeof message,
                 "communication step %.17g s: this controller steps once per sample period, %.17g s", h, period);
        return fail(m, message);
    }
    if (s[S_DIVERGED_AT] >= 0.0) {
        if (s[S_REPORTED] == 0.0) {
            s[S_REPORTED] = 1.0;
            fail(m, "the controller diverged (a non-finite measurement, input or RLS gain); it outputs NaN");
        }
        return MODEL_ERROR;
    }
    if (prepare(m) != 0) {
        char message[160];
        snprintf(message, sizeof message, "forgetting_factor = %g: the RLS needs 0 < lambda <= 1",
                 m->r[OFF_forgetting_factor]);
        return fail(m, message);
    }
    apply_law(m);
    int finite = isfinite(s[S_S_RLS]);
    for (int j = 0; j < NO; j++) finite = finite && isfinite(scratch->y_meas[j]);
    for (int i = 0; i < NI; i++) finite = finite && isfinite(scratch->u[i]);
    if (!finite) {
        char message[160];
        s[S_DIVERGED_AT] = s[S_K];
        s[S_REPORTED] = 1.0;
        snprintf(message, sizeof message,
                 "the controller diverged at its step %.0f (a non-finite measurement, input or RLS gain)", s[S_K]);
        model_outputs(m);
        return fail(m, message);
    }
    for (int j = 0; j < NO; j++) {
        double *y_window = s + A_Y_WINDOW + j * D;
        if (at_rest(m)) /* the plant has been at rest: y's history is its first measurement */
            for (int t = 0; t < D; t++) y_window[t] = scratch->y_meas[j];
        for (int t = 0; t < D - 1; t++) y_window[t] = y_window[t + 1];
        y_window[D - 1] = scratch->y_meas[j];
    }
    for (int i = 0; i < NI; i++) {
        double *u_window = s + A_U_WINDOW + i * D;
        for (int t = 0; t < D - 1; t++) u_window[t] = u_window[t + 1];
        u_window[D - 1] = scratch->u_bar[i];
        s[E_U_F_PREV + i] = s[E_U_F + i];
    }
    if (s[S_LEARNS] != 0.0) { /* both reservoirs, for step k+1 */
        double *preview = scratch->preview;
        for (int j = 0; j < NO; j++)
            for (int t = 0; t < D; t++)
                preview[j * D + t] = s[E_OUT_SCALE + j] * m->r[OFF_PREVIEW[j] + t] + s[E_OUT_OFFSET + j];
        matvec_rows_pair(s + A_W_RT, s + A_X_C, s + A_X_L, scratch->h, scratch->h2, R);
        leaky_tanh(s + A_X_C, s + A_W_INT, preview, s[S_LEAK], scratch->h, scratch->em1, scratch->bits);
        leaky_tanh(s + A_X_L, s + A_W_INT, s + A_Y_WINDOW, s[S_LEAK], scratch->h2, scratch->em1, scratch->bits);
    }
    s[S_K] += 1.0;
    s[S_PREPARED] = 0.0;
    s[S_FRESH] = 0.0;
    return MODEL_OK;
}

/* ---- the lifecycle: the saved controller, read from resources/ and checked ---- */

static uint32_t read_u32(const unsigned char *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static double read_f64(const unsigned char *p) {
    uint64_t bits = 0;
    for (int i = 7; i >= 0; i--) bits = (bits << 8) | p[i];
    double x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

int model_instantiate(ModelInstance *m) {
    char message[400];
    if (N_START + N_STORAGE != N_REALS) return fail(m, "built with the wrong storage size (esn_fmu.export)");
    if (!m->resource_dir) return fail(m, "no resource location given: the controller's state is a resource");
    size_t n_dir = strlen(m->resource_dir);
    char *path = (char *)malloc(n_dir + sizeof STATE_FILE);
    if (!path) return fail(m, "out of memory");
    memcpy(path, m->resource_dir, n_dir);
    memcpy(path + n_dir, STATE_FILE, sizeof STATE_FILE);
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(message, sizeof message, "cannot open the controller's state %.300s", path);
        free(path);
        return fail(m, message);
    }
    unsigned char *data = (unsigned char *)malloc(RESOURCE_SIZE + 1);
    size_t n = data ? fread(data, 1, RESOURCE_SIZE + 1, f) : 0;
    fclose(f);
    if (!data) { free(path); return fail(m, "out of memory"); }
    char digest[65];
    sha256_hex(data, n, digest);
    if (n != RESOURCE_SIZE || strcmp(digest, STATE_SHA256) != 0) {
        snprintf(message, sizeof message,
                 "the controller's state %.200s is damaged: %zu bytes with sha256 %.64s, expected %d bytes with sha256 "
                 "%.64s", path, n, digest, (int)RESOURCE_SIZE, STATE_SHA256);
        free(path);
        free(data);
        return fail(m, message);
    }
    free(path);
    if (memcmp(data, MAGIC, sizeof MAGIC) != 0 || read_u32(data + 8) != 2 || read_u32(data + 12) != R ||
        read_u32(data + 16) != D || read_u32(data + 20) != NI || read_u32(data + 24) != NO) {
        free(data);
        return fail(m, "the controller's state is not one this FMU was built for");
    }
    Scratch *scratch = (Scratch *)calloc(1, sizeof(Scratch));
    if (!scratch) { free(data); return fail(m, "out of memory"); }
    scratch->resource = data;
    m->model_data = scratch;
    return MODEL_OK;
}

int model_restart(ModelInstance *m) {
    Scratch *scratch = (Scratch *)m->model_data;
    const unsigned char *data = scratch->resource;
    double *s = STORE(m);
    s[S_LAW] = read_u32(data + 28);
    s[S_FEEDFORWARD] = read_u32(data + 32);
    s[S_FEEDBACK] = read_u32(data + 36);
    s[S_LEARNS] = read_u32(data + 40);
    const unsigned char *p = data + 48;
    for (int i = 0; i < N_SAVED_SCALARS; i++, p += 8) s[i] = read_f64(p);
    for (int i = 0; i < N_SAVED; i++, p += 8) s[E_U_MIN + i] = read_f64(p);
    s[S_PREPARED] = 0.0;
    s[S_REPORTED] = 0.0;
    s[S_FRESH] = 1.0;
    s[S_HOLD] = 1.0;
    return MODEL_OK;
}

void model_free(ModelInstance *m) {
    Scratch *scratch = (Scratch *)m->model_data;
    if (!scratch) return;
    free(scratch->resource);
    free(scratch);
    m->model_data = NULL;
}

/* a discrete-time controller: no continuous states, no events */
const size_t N_STATES = 0;
void model_get_states(const ModelInstance *m, double *x) { (void)m; (void)x; }
void model_set_states(ModelInstance *m, const double *x) { (void)m; (void)x; }
void model_derivatives(ModelInstance *m, double *dx) { (void)m; (void)dx; }
NO_EVENTS
