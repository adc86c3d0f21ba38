/* Two zones heated apart, coupled through a shared wall (plant_models/mimo.py is the reference):
 *   C_1 dx1/dt = P1 - (x1 - T_amb) / R_1 - (x1 - x2) / R_12
 *   C_2 dx2/dt = P2 - (x2 - T_amb) / R_2 + (x1 - x2) / R_12,    T1 = x1, T2 = x2   [K, W]
 * A heater gives no negative power: P is clamped to [0, P_max]. */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_x1, OFF_x2
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r;
    double P1 = clamp(r[OFF_P1], 0.0, r[OFF_P_max]), P2 = clamp(r[OFF_P2], 0.0, r[OFF_P_max]);
    double T1 = r[OFF_x1], T2 = r[OFF_x2], T_amb = r[OFF_T_amb];
    double wall = (T1 - T2) / r[OFF_R_12];
    dx[0] = (P1 - (T1 - T_amb) / r[OFF_R_1] - wall) / r[OFF_C_1];
    dx[1] = (P2 - (T2 - T_amb) / r[OFF_R_2] + wall) / r[OFF_C_2];
    r[OFF_der_x1] = dx[0], r[OFF_der_x2] = dx[1];
}
static void zoo_outputs(ModelInstance *m) {
    m->r[OFF_T1] = m->r[OFF_x1];
    m->r[OFF_T2] = m->r[OFF_x2];
}
int model_do_step(ModelInstance *m, double t, double h) { (void)t; return zoo_integrate(m, h); }
