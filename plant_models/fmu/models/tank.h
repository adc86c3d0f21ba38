/* What the tank models share: the level h as the one continuous state, and the Torricelli balance
 *
 *   A dh/dt = k_in u - k_out opening sqrt(max(h, 0)) - extra_outflow
 *
 * Include after variables.h (it uses the generated offsets of u, h, der(h), area, k_in, k_out).
 */
#ifndef ESN_FMU_TANK_H
#define ESN_FMU_TANK_H

#include <math.h>

#include "model.h"

const size_t N_STATES = 1;

void model_get_states(const ModelInstance *m, double *x) { x[0] = m->r[OFF_h]; }
void model_set_states(ModelInstance *m, const double *x) { m->r[OFF_h] = x[0]; }

/* dh/dt, also stored in der(h) */
static double tank_balance(ModelInstance *m, double opening, double extra_outflow) {
    double *r = m->r;
    double level = r[OFF_h] > 0.0 ? r[OFF_h] : 0.0;
    r[OFF_der_h] = (r[OFF_k_in] * r[OFF_u] - r[OFF_k_out] * opening * sqrt(level) - extra_outflow) / r[OFF_area];
    return r[OFF_der_h];
}

/* y = h, with the derivative (and, for models with events, the indicators) brought up to date */
static void tank_outputs(ModelInstance *m, int with_indicators) {
    double dx, z[4];
    m->r[OFF_y] = m->r[OFF_h];
    model_derivatives(m, &dx);
    if (with_indicators) model_event_indicators(m, z);
}

#endif
