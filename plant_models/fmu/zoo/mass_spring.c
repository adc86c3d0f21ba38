/* A lightly damped mass on a spring (momentum):
 *   mass x'' = F - damping x' - stiffness x,   y = x   [N, m]
 * The force is clamped to [-F_max, F_max]. */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_x, OFF_v
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r, F = clamp(r[OFF_u], -r[OFF_F_max], r[OFF_F_max]);
    dx[0] = r[OFF_v];
    dx[1] = (F - r[OFF_damping] * r[OFF_v] - r[OFF_stiffness] * r[OFF_x]) / r[OFF_mass];
}
static void zoo_outputs(ModelInstance *m) { m->r[OFF_y] = m->r[OFF_x]; }
int model_do_step(ModelInstance *m, double t, double h) { (void)t; return zoo_integrate(m, h); }
