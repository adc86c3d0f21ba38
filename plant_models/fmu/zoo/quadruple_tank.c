/* Quadruple-tank process (Johansson 2000; plant_models/mimo.py is the reference it is checked
 * against, operation for operation):
 *   A1 dx1/dt = -a1 sqrt(2 g x1) + a3 sqrt(2 g x3) + gamma1 k1 v1
 *   A2 dx2/dt = -a2 sqrt(2 g x2) + a4 sqrt(2 g x4) + gamma2 k2 v2
 *   A3 dx3/dt = -a3 sqrt(2 g x3) + (1 - gamma2) k2 v2
 *   A4 dx4/dt = -a4 sqrt(2 g x4) + (1 - gamma1) k1 v1,    h1 = x1, h2 = x2   [cm, V]
 * A pump gives no negative flow: v is clamped to [0, v_max]; an empty tank has no outflow. */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_x1, OFF_x2, OFF_x3, OFF_x4
#include "zoo.h"

static double outflow(const double *r, double area, double level) {
    return area * sqrt(2.0 * r[OFF_g] * (level > 0.0 ? level : 0.0));
}

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r;
    double v1 = clamp(r[OFF_v1], 0.0, r[OFF_v_max]), v2 = clamp(r[OFF_v2], 0.0, r[OFF_v_max]);
    double q1 = r[OFF_k1] * v1, q2 = r[OFF_k2] * v2;
    double o1 = outflow(r, r[OFF_a1], r[OFF_x1]), o2 = outflow(r, r[OFF_a2], r[OFF_x2]);
    double o3 = outflow(r, r[OFF_a3], r[OFF_x3]), o4 = outflow(r, r[OFF_a4], r[OFF_x4]);
    dx[0] = (-o1 + o3 + r[OFF_gamma1] * q1) / r[OFF_A1];
    dx[1] = (-o2 + o4 + r[OFF_gamma2] * q2) / r[OFF_A2];
    dx[2] = (-o3 + (1.0 - r[OFF_gamma2]) * q2) / r[OFF_A3];
    dx[3] = (-o4 + (1.0 - r[OFF_gamma1]) * q1) / r[OFF_A4];
    r[OFF_der_x1] = dx[0], r[OFF_der_x2] = dx[1], r[OFF_der_x3] = dx[2], r[OFF_der_x4] = dx[3];
}
static void zoo_outputs(ModelInstance *m) {
    m->r[OFF_h1] = m->r[OFF_x1];
    m->r[OFF_h2] = m->r[OFF_x2];
}
int model_do_step(ModelInstance *m, double t, double h) { (void)t; return zoo_integrate(m, h); }
