/* A tank with an overflow weir: state events driven by the input.
 *
 *   A dh/dt = k_in u - k_out sqrt(h) - overflowing k_weir (h - h_weir),   y = h
 *
 * `overflowing` is a discrete state, as a modelling tool makes of `if h > h_weir`: it changes
 * only at events, located by the event indicator z = h - h_weir (shifted by a small hysteresis
 * so that the mode chosen at the event is unambiguous).  An importer that ignores state events
 * keeps the weir shut and lets the level rise above it.
 */
#include <math.h>

#include "model.h"
#include "variables.h"

const size_t N_STATES = 1;
static const double HYSTERESIS = 1e-8;

void model_get_states(const ModelInstance *m, double *x) { x[0] = m->r[OFF_h]; }
void model_set_states(ModelInstance *m, const double *x) { m->r[OFF_h] = x[0]; }

void model_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r;
    double level = r[OFF_h] > 0.0 ? r[OFF_h] : 0.0;
    double above = r[OFF_h] - r[OFF_h_weir];
    r[OFF_overflow] = m->mode ? r[OFF_k_weir] * (above > 0.0 ? above : 0.0) : 0.0;
    dx[0] = (r[OFF_k_in] * r[OFF_u] - r[OFF_k_out] * sqrt(level) - r[OFF_overflow]) / r[OFF_area];
    r[OFF_der_h] = dx[0];
}

void model_event_indicators(ModelInstance *m, double *z) {
    z[0] = m->r[OFF_h] - m->r[OFF_h_weir] + (m->mode ? HYSTERESIS : -HYSTERESIS);
    m->r[OFF_z] = z[0];
}

void model_event_update(ModelInstance *m, EventUpdate *ev) {
    m->mode = m->r[OFF_h] > m->r[OFF_h_weir];
    m->r[OFF_overflowing] = m->mode;
    ev->values_changed = 0;
    ev->terminate = 0;
}

int model_step_event(ModelInstance *m) { (void)m; return 0; }

void model_outputs(ModelInstance *m) {
    double dx, z;
    m->r[OFF_y] = m->r[OFF_h];
    model_derivatives(m, &dx);
    model_event_indicators(m, &z);
}

int model_do_step(ModelInstance *m, double t, double h) { return event_do_step(m, t, h, (int)m->r[OFF_substeps]); }
