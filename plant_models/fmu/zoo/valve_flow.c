/* Flow through a valve with backlash and a rate-limited positioner: the stem follows the command
 * (percent) at most `rate` %/s and only once the command leaves the dead band of width `backlash`;
 * the flow follows the stem with time constant tau
 *   tau dq/dt = q_max p / 100 - q,   y = q   [%, m3/h] */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_q
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r;
    dx[0] = (r[OFF_q_max] * r[OFF_p] / 100.0 - r[OFF_q]) / r[OFF_tau];
}
static void zoo_outputs(ModelInstance *m) { m->r[OFF_y] = m->r[OFF_q]; }
int model_do_step(ModelInstance *m, double t, double h) {
    (void)t;
    double *r = m->r, c = clamp(r[OFF_u], 0.0, 100.0), half = r[OFF_backlash] / 2.0, p = r[OFF_p];
    double target = c > p + half ? c - half : (c < p - half ? c + half : p);
    double most = r[OFF_rate] * h;
    r[OFF_p] = p + clamp(target - p, -most, most);
    return zoo_integrate(m, h);
}
