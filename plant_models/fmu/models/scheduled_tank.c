/* A tank whose outflow valve follows a schedule: time events.
 *
 *   A dh/dt = k_in u - k_out v sqrt(h),   y = h,   v = 1 (open) or throttle (throttled)
 *
 * The valve is open on [0, period), throttled on [period, 2 period), open again, and so on; each
 * switch is a time event the FMU announces in advance (nextEventTime).  The valve is a discrete
 * state: an importer that does not stop at the announced times keeps the old valve position.
 */
#include <math.h>

#include "model.h"
#include "variables.h"

const size_t N_STATES = 1;

void model_get_states(const ModelInstance *m, double *x) { x[0] = m->r[OFF_h]; }
void model_set_states(ModelInstance *m, const double *x) { m->r[OFF_h] = x[0]; }

void model_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r;
    double level = r[OFF_h] > 0.0 ? r[OFF_h] : 0.0;
    double opening = m->mode ? r[OFF_throttle] : 1.0;
    dx[0] = (r[OFF_k_in] * r[OFF_u] - r[OFF_k_out] * opening * sqrt(level)) / r[OFF_area];
    r[OFF_der_h] = dx[0];
}

void model_event_indicators(ModelInstance *m, double *z) { (void)m; (void)z; }

void model_event_update(ModelInstance *m, EventUpdate *ev) {
    double period = m->r[OFF_period];
    double switches = floor((m->time + 1e-9 * fmax(1.0, fabs(m->time))) / period);
    m->mode = ((long)switches) % 2 != 0;
    m->r[OFF_valve] = m->mode ? m->r[OFF_throttle] : 1.0;
    m->has_next_event = 1;
    m->next_event_time = (switches + 1.0) * period;
    ev->values_changed = 0;
    ev->terminate = 0;
}

int model_step_event(ModelInstance *m) { (void)m; return 0; }

void model_outputs(ModelInstance *m) {
    double dx;
    m->r[OFF_y] = m->r[OFF_h];
    model_derivatives(m, &dx);
}

int model_do_step(ModelInstance *m, double t, double h) { return event_do_step(m, t, h, (int)m->r[OFF_substeps]); }
