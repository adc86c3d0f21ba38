/* A reference source for the container tests: y_ref and its preview, all at `level` (an FMU,
 * because FMPy's container FMU cannot take an array as its own input). */
#include "variables.h"
#include "reference_size.h"

const size_t N_STATES = 0;

void model_outputs(ModelInstance *m) {
    m->r[OFF_y_ref] = m->r[OFF_level];
    for (int i = 0; i < PREVIEW; i++) m->r[OFF_preview + i] = m->r[OFF_level];
}

int model_do_step(ModelInstance *m, double t, double h) { (void)m; (void)t; (void)h; return MODEL_OK; }
void model_get_states(const ModelInstance *m, double *x) { (void)m; (void)x; }
void model_set_states(ModelInstance *m, const double *x) { (void)m; (void)x; }
void model_derivatives(ModelInstance *m, double *dx) { (void)m; (void)dx; }
NO_EVENTS
