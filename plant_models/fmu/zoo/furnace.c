/* Furnace, first order plus dead time: the heater's power reaches the load dead_time later
 *   tau dT/dt = T_0 + gain u(t - dead_time) - T,   y = T   [%, degC]
 * The dead time is a whole number of communication steps (at most 16), kept in `delay_line`. */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_T
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r;
    dx[0] = (r[OFF_T_0] + r[OFF_gain] * r[OFF_u_delayed] - r[OFF_T]) / r[OFF_tau];
}
static void zoo_outputs(ModelInstance *m) { m->r[OFF_y] = m->r[OFF_T]; }
int model_do_step(ModelInstance *m, double t, double h) {
    (void)t;
    int status = zoo_delay(m, h, OFF_u, OFF_delay_line, OFF_u_delayed, m->r[OFF_dead_time]);
    return status == MODEL_OK ? zoo_integrate(m, h) : status;
}
