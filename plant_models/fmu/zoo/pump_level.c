/* Integrating level: a pump fills a tank that a constant demand empties; the level stops at the
 * bottom and at the brim
 *   A dh/dt = k_pump u - q_demand,   0 <= h <= h_max,   y = h   [%, m] */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_h
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r, u = clamp(r[OFF_u], 0.0, 100.0);
    double rate = (r[OFF_k_pump] * u - r[OFF_q_demand]) / r[OFF_area];
    if ((r[OFF_h] <= 0.0 && rate < 0.0) || (r[OFF_h] >= r[OFF_h_max] && rate > 0.0)) rate = 0.0;
    dx[0] = rate;
}
static void zoo_outputs(ModelInstance *m) { m->r[OFF_y] = m->r[OFF_h]; }
int model_do_step(ModelInstance *m, double t, double h) {
    (void)t;
    int status = zoo_integrate(m, h);
    m->r[OFF_h] = clamp(m->r[OFF_h], 0.0, m->r[OFF_h_max]);
    return status;
}
