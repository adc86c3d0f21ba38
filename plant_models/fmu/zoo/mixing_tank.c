/* A mixing tank whose level and temperature a hot and a cold valve set (plant_models/mimo.py is
 * the reference):
 *   area dx1/dt = q_hot + q_cold - c_out sqrt(x1)
 *   area max(x1, h_min) dx2/dt = q_hot (T_hot - x2) + q_cold (T_cold - x2),   h = x1, T = x2
 * with q = q_max v / 100 for each valve opening v in [0, 100] %. */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_x1, OFF_x2
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r;
    double q_hot = r[OFF_q_max] * clamp(r[OFF_v_hot], 0.0, 100.0) / 100.0;
    double q_cold = r[OFF_q_max] * clamp(r[OFF_v_cold], 0.0, 100.0) / 100.0;
    double h = r[OFF_x1], T = r[OFF_x2];
    double q_out = r[OFF_c_out] * sqrt(h > 0.0 ? h : 0.0);
    double depth = h > r[OFF_h_min] ? h : r[OFF_h_min];
    dx[0] = (q_hot + q_cold - q_out) / r[OFF_area];
    dx[1] = (q_hot * (r[OFF_T_hot] - T) + q_cold * (r[OFF_T_cold] - T)) / (r[OFF_area] * depth);
    r[OFF_der_x1] = dx[0], r[OFF_der_x2] = dx[1];
}
static void zoo_outputs(ModelInstance *m) {
    m->r[OFF_h] = m->r[OFF_x1];
    m->r[OFF_T] = m->r[OFF_x2];
}
int model_do_step(ModelInstance *m, double t, double h) { (void)t; return zoo_integrate(m, h); }
