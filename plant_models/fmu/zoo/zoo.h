/* What the plant-zoo models share: continuous states at the offsets listed in ZOO_STATES, integrated
 * in co-simulation by `substeps` classical Runge-Kutta 4 steps per communication step (rk4_step).
 *
 * Include after variables.h, with ZOO_STATES defined as the states' offsets (OFF_x, OFF_v, ...).
 * A model defines zoo_derivatives (dx from r[] and the states) and zoo_outputs.
 */
#ifndef ESN_FMU_ZOO_H
#define ESN_FMU_ZOO_H

#include <math.h>

#include "model.h"

static const size_t STATE_OFFSETS[] = {ZOO_STATES};
const size_t N_STATES = sizeof(STATE_OFFSETS) / sizeof(STATE_OFFSETS[0]);

static void zoo_derivatives(ModelInstance *m, double *dx);
static void zoo_outputs(ModelInstance *m);

NO_EVENTS

void model_get_states(const ModelInstance *m, double *x) {
    for (size_t i = 0; i < N_STATES; i++) x[i] = m->r[STATE_OFFSETS[i]];
}
void model_set_states(ModelInstance *m, const double *x) {
    for (size_t i = 0; i < N_STATES; i++) m->r[STATE_OFFSETS[i]] = x[i];
}
void model_derivatives(ModelInstance *m, double *dx) { zoo_derivatives(m, dx); }
void model_outputs(ModelInstance *m) { zoo_outputs(m); }

/* `substeps` RK4 steps over h; an error if a state leaves the finite numbers */
static int zoo_integrate(ModelInstance *m, double h) {
    int n = (int)m->r[OFF_substeps];
    if (n < 1) n = 1;
    for (int i = 0; i < n; i++) rk4_step(m, h / n);
    for (size_t i = 0; i < N_STATES; i++)
        if (!isfinite(m->r[STATE_OFFSETS[i]])) return MODEL_ERROR;
    return MODEL_OK;
}

static double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* A transport delay of whole communication steps (the furnace's, the cooler's): the input at r[input]
 * (clamped to [0, 100] %) joins a line of the last 17 steps' inputs at r[line]; the one of `dead_time`
 * ago (at most 16 steps) goes to r[delayed], 0 before it arrives. MODEL_ERROR for a longer delay. */
static inline int zoo_delay(ModelInstance *m, double h, size_t input, size_t line, size_t delayed,
                            double dead_time) {
    double *r = m->r, *past = &r[line];
    int n = (int)floor(dead_time / h + 0.5);
    if (n < 0 || n > 16) return MODEL_ERROR;
    long k = m->steps;
    past[k % 17] = clamp(r[input], 0.0, 100.0);
    r[delayed] = k >= n ? past[(k - n) % 17] : 0.0;
    return MODEL_OK;
}

#endif
