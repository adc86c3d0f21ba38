/* Heat exchanger (a Hammerstein chain): an equal-percentage valve (a static nonlinearity) sets the
 * hot-water flow, and the outlet temperature follows it through two lags
 *   w = (R^(u/100 - 1) - 1/R) / (1 - 1/R)   (0 to 1, rangeability R)
 *   tau_1 dT1/dt = T_in + dT_max w - T1,  tau_2 dT2/dt = T1 - T2,  y = T2   [%, degC] */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_T1, OFF_T2
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r, u = clamp(r[OFF_u], 0.0, 100.0), R = r[OFF_rangeability];
    double w = (pow(R, u / 100.0 - 1.0) - 1.0 / R) / (1.0 - 1.0 / R);
    dx[0] = (r[OFF_T_in] + r[OFF_dT_max] * w - r[OFF_T1]) / r[OFF_tau_1];
    dx[1] = (r[OFF_T1] - r[OFF_T2]) / r[OFF_tau_2];
}
static void zoo_outputs(ModelInstance *m) { m->r[OFF_y] = m->r[OFF_T2]; }
int model_do_step(ModelInstance *m, double t, double h) { (void)t; return zoo_integrate(m, h); }
