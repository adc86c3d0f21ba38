/* A tank whose outflow valve follows a schedule: time events.
 *
 *   A dh/dt = k_in u - k_out v sqrt(h),   y = h,   v = 1 (open) or throttle (throttled)
 *
 * The valve is open on [0, period), throttled on [period, 2 period), open again, and so on; each
 * switch is a time event the FMU announces in advance (nextEventTime).  The valve is a discrete
 * state: an importer that does not stop at the announced times keeps the old valve position.
 */
#include "model.h"
#include "variables.h"
#include "tank.h"

void model_derivatives(ModelInstance *m, double *dx) { dx[0] = tank_balance(m, m->mode ? m->r[OFF_throttle] : 1.0, 0.0); }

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

void model_outputs(ModelInstance *m) { tank_outputs(m, 0); }

int model_do_step(ModelInstance *m, double t, double h) { return event_do_step(m, t, h, (int)m->r[OFF_substeps]); }
