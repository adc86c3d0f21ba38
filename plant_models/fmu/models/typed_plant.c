/* A discrete plant with a variable of every type, for the importer's typed values:
 *
 *   y[k+1] = a y[k] + (enabled ? gain f(u[k]) : 0),   f(u) = u (mode linear) or tanh(u) (saturating)
 *
 * applied `repeat` (Int32) times per doStep; `label` (String) sets `label_length` (Int32);
 * `count` (Int32) and `positive` (Boolean) are locals to record.  u and y are Float32 in FMI 3.
 */
#include <math.h>
#include <string.h>

#include "model.h"
#include "variables.h"

const size_t N_STATES = 0;
NO_EVENTS

int model_do_step(ModelInstance *m, double t, double h) {
    (void)t; (void)h;
    double *r = m->r;
    int n = (int)r[OFF_repeat];
    for (int i = 0; i < (n < 1 ? 1 : n); i++) {
        double f = (int)r[OFF_mode] == 2 ? tanh(r[OFF_u]) : r[OFF_u];
        r[OFF_y] = r[OFF_a] * r[OFF_y] + (r[OFF_enabled] != 0.0 ? r[OFF_gain] * f : 0.0);
        r[OFF_count] += 1.0;
    }
    r[OFF_positive] = r[OFF_y] > 0.0;
    return MODEL_OK;
}

void model_get_states(const ModelInstance *m, double *x) { (void)m; (void)x; }
void model_set_states(ModelInstance *m, const double *x) { (void)m; (void)x; }
void model_derivatives(ModelInstance *m, double *dx) { (void)m; (void)dx; }
void model_outputs(ModelInstance *m) { m->r[OFF_label_length] = (double)strlen(m->strings[STR_label]); }
