/* A flush tank: events that change the continuous state.
 *
 *   A dh/dt = k_in u - k_out sqrt(h),   y = h
 *
 * When the level reaches h_flush, a siphon empties the tank to h_reset at once (a state event
 * whose update resets the state, as a bouncing ball's does).  With step_events = 1 the FMU also
 * asks for event mode after every completed integrator step (as tools do for dynamic state
 * selection), to exercise that path.  With max_flushes >= 0 the FMU asks to terminate the
 * simulation at the flush after that many (terminateSimulation inside event iteration).
 */
#include "model.h"
#include "variables.h"
#include "tank.h"

void model_derivatives(ModelInstance *m, double *dx) { dx[0] = tank_balance(m, 1.0, 0.0); }

void model_event_indicators(ModelInstance *m, double *z) {
    z[0] = m->r[OFF_h_flush] - m->r[OFF_h];
    m->r[OFF_z] = z[0];
}

void model_event_update(ModelInstance *m, EventUpdate *ev) {
    double *r = m->r;
    ev->values_changed = 0;
    ev->terminate = 0;
    if (r[OFF_h] >= r[OFF_h_flush] - 1e-9) {
        r[OFF_h] = r[OFF_h_reset];
        r[OFF_flushes] += 1.0;
        ev->values_changed = 1;
        if (r[OFF_max_flushes] >= 0.0 && r[OFF_flushes] > r[OFF_max_flushes]) {
            m->log(m, MODEL_WARNING, "logEvents", "flush tank: more flushes than max_flushes, terminating");
            ev->terminate = 1;
        }
    }
}

int model_step_event(ModelInstance *m) { return m->r[OFF_step_events] != 0.0; }

void model_outputs(ModelInstance *m) { tank_outputs(m, 1); }

int model_do_step(ModelInstance *m, double t, double h) { return event_do_step(m, t, h, (int)m->r[OFF_substeps]); }
