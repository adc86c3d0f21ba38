/* Nonlinear 1 in other units (the scale-invariance test of issue 22): the FMU's input is u' = 100 u
 * and its output y' = 300 + 10 y, where u and y are the paper's (section 3.1); its declared ranges
 * are the images of the normalised ranges, [0, 100] and [300, 370]. */
#include "model.h"
#include "variables.h"
#include "nonlinear.h"

const size_t N_STATES = 0;
NO_EVENTS

int model_do_step(ModelInstance *m, double t, double h) {
    (void)t; (void)h;
    double *r = m->r, y = r[OFF_y_paper], y_prev = r[OFF_y_prev];
    r[OFF_y_prev] = y;
    r[OFF_y_paper] = nonlinear_next(&r[OFF_coefficients], y, y_prev, r[OFF_u] / 100.0);
    r[OFF_y] = 300.0 + 10.0 * r[OFF_y_paper];
    return MODEL_OK;
}

void model_get_states(const ModelInstance *m, double *x) { (void)m; (void)x; }
void model_set_states(ModelInstance *m, const double *x) { (void)m; (void)x; }
void model_derivatives(ModelInstance *m, double *dx) { (void)m; (void)dx; }
void model_outputs(ModelInstance *m) { (void)m; }
