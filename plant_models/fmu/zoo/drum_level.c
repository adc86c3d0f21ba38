/* Boiler drum level (non-minimum phase: shrink and swell): more feedwater first lowers the level
 *   G(s) = gain (1 - T_z s) / ((1 + T_1 s)(1 + T_2 s)) on (u - u_0)
 *   T_1 dx1/dt = gain (u - u_0) - x1,  T_2 dx2/dt = x1 - x2,  y = x2 - T_z dx2/dt   [kg/s, mm] */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_x1, OFF_x2
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r;
    dx[0] = (r[OFF_gain] * (r[OFF_u] - r[OFF_u_0]) - r[OFF_x1]) / r[OFF_T_1];
    dx[1] = (r[OFF_x1] - r[OFF_x2]) / r[OFF_T_2];
}
static void zoo_outputs(ModelInstance *m) {
    double *r = m->r;
    r[OFF_y] = r[OFF_x2] - r[OFF_T_z] * (r[OFF_x1] - r[OFF_x2]) / r[OFF_T_2];
}
int model_do_step(ModelInstance *m, double t, double h) { (void)t; return zoo_integrate(m, h); }
