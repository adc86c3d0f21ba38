/* Cooler (what tool exports are full of): a negative gain, a transport delay, a start away from rest
 *   tau dT/dt = T_in - T - gain v(t - dead_time),   y = T   [%, degC]
 * Opening the cooling-water valve v lowers the outlet temperature; the water reaches the exchanger
 * dead_time later (a whole number of steps, at most 16). The outlet starts at T_start, hotter than
 * the T_in it settles to with the valve shut. */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_T
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r;
    dx[0] = (r[OFF_T_in] - r[OFF_T] - r[OFF_gain] * r[OFF_v_delayed]) / r[OFF_tau];
}
static void zoo_outputs(ModelInstance *m) { m->r[OFF_y] = m->r[OFF_T]; }
int model_do_step(ModelInstance *m, double t, double h) {
    (void)t;
    int status = zoo_delay(m, h, OFF_u, OFF_delay_line, OFF_v_delayed, m->r[OFF_dead_time]);
    return status == MODEL_OK ? zoo_integrate(m, h) : status;
}
