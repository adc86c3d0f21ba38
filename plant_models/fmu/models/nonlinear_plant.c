/* The paper's discrete-time plants as one FMU (Nonlinear 1 / 2 / switching, sections 3.1-3.2):
 *
 *   c y_{k+1}^3 = y_k^a / (b + y_{k-1}^6) + (g tanh u_k)^q
 *
 * with coefficients before[] = {c, a, b, g, q} for steps k < switch_step and after[] from then on.
 * One doStep advances one sample, whatever the communication step size.
 */
#include <math.h>

#include "model.h"
#include "variables.h"
#include "nonlinear.h"

const size_t N_STATES = 0;
NO_EVENTS

int model_do_step(ModelInstance *m, double t, double h) {
    (void)t; (void)h;
    double *r = m->r;
    const double *c = ((double)m->steps < r[OFF_switch_step]) ? &r[OFF_before] : &r[OFF_after];
    double y = r[OFF_y], y_prev = r[OFF_y_prev];
    r[OFF_y_prev] = y;
    r[OFF_y] = nonlinear_next(c, y, y_prev, r[OFF_u]);
    return MODEL_OK;
}

void model_get_states(const ModelInstance *m, double *x) { (void)m; (void)x; }
void model_set_states(ModelInstance *m, const double *x) { (void)m; (void)x; }
void model_derivatives(ModelInstance *m, double *dx) { (void)m; (void)dx; }
void model_outputs(ModelInstance *m) { (void)m; }
