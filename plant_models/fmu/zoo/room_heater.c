/* Room heater (thermal: slow, a large offset, a power input):
 *   C dT/dt = P - (T - T_amb) / R_th,   y = T   [K, W]
 * The heater gives no negative power: P is clamped at 0 (and at P_max). */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_T
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r, P = clamp(r[OFF_u], 0.0, r[OFF_P_max]);
    dx[0] = (P - (r[OFF_T] - r[OFF_T_amb]) / r[OFF_R_th]) / r[OFF_C_th];
}
static void zoo_outputs(ModelInstance *m) { m->r[OFF_y] = m->r[OFF_T]; }
int model_do_step(ModelInstance *m, double t, double h) { (void)t; return zoo_integrate(m, h); }
