/* Tank with square-root outflow (Torricelli): inflow q in litres per second, level h in metres
 *   A dh/dt = q / 1000 - a sqrt(2 g max(h, 0)),   y = h   [L/s, m] */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_h
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r, h = r[OFF_h] > 0.0 ? r[OFF_h] : 0.0, q = r[OFF_u] > 0.0 ? r[OFF_u] : 0.0;
    dx[0] = (q / 1000.0 - r[OFF_outlet_area] * sqrt(2.0 * 9.81 * h)) / r[OFF_area];
}
static void zoo_outputs(ModelInstance *m) { m->r[OFF_y] = m->r[OFF_h] > 0.0 ? m->r[OFF_h] : 0.0; }
int model_do_step(ModelInstance *m, double t, double h) { (void)t; return zoo_integrate(m, h); }
