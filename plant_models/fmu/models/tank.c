/* A continuous-time nonlinear tank (Torricelli outflow):
 *
 *   A dh/dt = k_in u - k_out sqrt(max(h, 0)),   y = h
 *
 * Model exchange exposes the level h as the continuous state; co-simulation integrates it with
 * `substeps` classical Runge-Kutta steps per communication step.
 */
#include "model.h"
#include "variables.h"
#include "tank.h"

NO_EVENTS

void model_derivatives(ModelInstance *m, double *dx) { dx[0] = tank_balance(m, 1.0, 0.0); }

void model_outputs(ModelInstance *m) { tank_outputs(m, 0); }

int model_do_step(ModelInstance *m, double t, double h) {
    (void)t;
    int n = (int)m->r[OFF_substeps];
    if (n < 1) n = 1;
    for (int i = 0; i < n; i++) rk4_step(m, h / n);
    return isfinite(m->r[OFF_h]) ? MODEL_OK : MODEL_ERROR;
}
