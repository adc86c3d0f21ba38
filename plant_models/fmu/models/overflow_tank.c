/* A tank with an overflow weir: state events driven by the input.
 *
 *   A dh/dt = k_in u - k_out sqrt(h) - overflowing k_weir (h - h_weir),   y = h
 *
 * `overflowing` is a discrete state, as a modelling tool makes of `if h > h_weir`: it changes
 * only at events, located by the event indicator z = h - h_weir (shifted by a small hysteresis
 * so that the mode chosen at the event is unambiguous).  An importer that ignores state events
 * keeps the weir shut and lets the level rise above it.
 */
#include "model.h"
#include "variables.h"
#include "tank.h"

static const double HYSTERESIS = 1e-8;

void model_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r;
    double above = r[OFF_h] - r[OFF_h_weir];
    r[OFF_overflow] = m->mode ? r[OFF_k_weir] * (above > 0.0 ? above : 0.0) : 0.0;
    dx[0] = tank_balance(m, 1.0, r[OFF_overflow]);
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

void model_outputs(ModelInstance *m) { tank_outputs(m, 1); }

int model_do_step(ModelInstance *m, double t, double h) { return event_do_step(m, t, h, (int)m->r[OFF_substeps]); }
