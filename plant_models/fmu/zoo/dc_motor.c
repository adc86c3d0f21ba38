/* DC motor (fast, a bipolar actuator): armature voltage V in, speed w out
 *   L di/dt = V - R i - K w,   J dw/dt = K i - b w,   y = w   [V, rad/s] */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_i, OFF_w
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r;
    dx[0] = (r[OFF_u] - r[OFF_R] * r[OFF_i] - r[OFF_K] * r[OFF_w]) / r[OFF_L];
    dx[1] = (r[OFF_K] * r[OFF_i] - r[OFF_b] * r[OFF_w]) / r[OFF_J];
}
static void zoo_outputs(ModelInstance *m) { m->r[OFF_y] = m->r[OFF_w]; }
int model_do_step(ModelInstance *m, double t, double h) { (void)t; return zoo_integrate(m, h); }
