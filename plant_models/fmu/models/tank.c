/* A continuous-time nonlinear tank (Torricelli outflow):
 *
 *   A dh/dt = k_in u - k_out sqrt(max(h, 0)),   y = h
 *
 * Model exchange exposes the level h as the continuous state; co-simulation integrates it with
 * `substeps` classical Runge-Kutta steps per communication step.
 */
#include <math.h>

#include "model.h"
#include "variables.h"

const size_t N_STATES = 1;
NO_EVENTS

void model_get_states(const ModelInstance *m, double *x) { x[0] = m->r[OFF_h]; }
void model_set_states(ModelInstance *m, const double *x) { m->r[OFF_h] = x[0]; }

void model_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r;
    double level = r[OFF_h] > 0.0 ? r[OFF_h] : 0.0;
    dx[0] = (r[OFF_k_in] * r[OFF_u] - r[OFF_k_out] * sqrt(level)) / r[OFF_area];
    r[OFF_der_h] = dx[0];
}

void model_outputs(ModelInstance *m) {
    double dx;
    m->r[OFF_y] = m->r[OFF_h];
    model_derivatives(m, &dx);
}

int model_do_step(ModelInstance *m, double t, double h) {
    (void)t;
    int n = (int)m->r[OFF_substeps];
    if (n < 1) n = 1;
    for (int i = 0; i < n; i++) rk4_step(m, h / n);
    return isfinite(m->r[OFF_h]) ? MODEL_OK : MODEL_ERROR;
}
