/* A drive line written the way a modelling tool exports one: 18 continuous states, 25 event
 * indicators, clutch-like state events and mode switches.
 *
 * Nine inertias in a chain (angles phi_i and speeds w_i, i = 0..8); mass 0 is driven by the motor
 * torque u, mass 8 drives a viscous load and, above w_max, a brake.  Each neighbouring pair is
 * coupled by a spring-damper (k, d) through a friction clutch of capacity T_max_i = t_max + i dt_max:
 *
 *   engaged:   tau_i = k e_i + d (w_i - w_{i+1}),  e_i the spring's deflection
 *   slipping:  tau_i = mu T_max_i s_i              (s_i = +-1, the direction the sides slip apart)
 *
 * and the odd couplings also have gear backlash: e_i = delta_i -+ lash in contact, no torque inside
 * the gap.  delta_i = phi_i - phi_{i+1} - theta0_i, where theta0_i, a discrete state, re-seats the
 * spring when a clutch sticks again, so that the torque does not jump.  The discrete states (the
 * clutches' modes and directions, the gears' contact sides, the brake) change only at events, as a
 * tool makes of `if` clauses, located by these event indicators (a small hysteresis keeps the mode
 * chosen at an event unambiguous):
 *
 *   z[i]       i = 0..7   engaged: T_max_i - |spring torque|      slipping: constant 1
 *   z[8 + i]   i = 0..7   slipping: s_i (w_i - w_{i+1})            engaged: constant 1
 *   z[16 + j]  j = 0..7   the gear of coupling 2 (j/2) + 1 at its two flanks: delta - lash, delta + lash
 *   z[24]                 w_8 - w_max (the brake)
 */
#include <math.h>

#include "model.h"
#include "variables.h"

#define N_MASS 9
#define N_COUPLING 8

const size_t N_STATES = 2 * N_MASS;

static const double HYSTERESIS = 1e-9;

static double *phi(ModelInstance *m) { return &m->r[OFF_phi_0]; }
static double *w(ModelInstance *m) { return &m->r[OFF_w_0]; }
static double *engaged(ModelInstance *m) { return &m->r[OFF_engaged_0]; }
static double *direction(ModelInstance *m) { return &m->r[OFF_direction_0]; }
static double *contact(ModelInstance *m) { return &m->r[OFF_contact_0]; }
static double *theta0(ModelInstance *m) { return &m->r[OFF_theta0_0]; }

static int has_lash(int i) { return i % 2 == 1; }

static double capacity(ModelInstance *m, int i) { return m->r[OFF_t_max] + i * m->r[OFF_dt_max]; }

static double deflection(ModelInstance *m, int i) { return phi(m)[i] - phi(m)[i + 1] - theta0(m)[i]; }

/* the spring-damper's torque if the clutch held, with the gear's current contact side */
static double spring_torque(ModelInstance *m, int i) {
    double *r = m->r, delta = deflection(m, i), dw = w(m)[i] - w(m)[i + 1], e = delta;
    if (has_lash(i)) {
        int side = (int)contact(m)[i / 2];
        if (side == 0) return 0.0;
        e = delta - side * r[OFF_lash];
    }
    return r[OFF_k] * e + r[OFF_d] * dw;
}

static double coupling_torque(ModelInstance *m, int i) {
    if (engaged(m)[i] != 0.0) return spring_torque(m, i);
    return m->r[OFF_mu] * capacity(m, i) * direction(m)[i];
}

void model_get_states(const ModelInstance *m, double *x) {
    for (int i = 0; i < N_MASS; i++) {
        x[i] = m->r[OFF_phi_0 + i];
        x[N_MASS + i] = m->r[OFF_w_0 + i];
    }
}

void model_set_states(ModelInstance *m, const double *x) {
    for (int i = 0; i < N_MASS; i++) {
        m->r[OFF_phi_0 + i] = x[i];
        m->r[OFF_w_0 + i] = x[N_MASS + i];
    }
}

void model_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r, tau[N_COUPLING];
    for (int i = 0; i < N_COUPLING; i++) tau[i] = coupling_torque(m, i);
    for (int i = 0; i < N_MASS; i++) {
        double torque = -r[OFF_friction] * w(m)[i];
        if (i == 0) torque += r[OFF_gain] * r[OFF_u];
        if (i > 0) torque += tau[i - 1];
        if (i < N_COUPLING) torque -= tau[i];
        if (i == N_MASS - 1) {
            torque -= r[OFF_c_load] * w(m)[i];
            if (r[OFF_braking] != 0.0) torque -= r[OFF_k_brake] * (w(m)[i] - r[OFF_w_max]);
        }
        dx[i] = w(m)[i];
        dx[N_MASS + i] = torque / r[OFF_inertia];
        r[OFF_der_phi_0 + i] = dx[i];
        r[OFF_der_w_0 + i] = dx[N_MASS + i];
    }
}

void model_event_indicators(ModelInstance *m, double *z) {
    double *r = m->r;
    for (int i = 0; i < N_COUPLING; i++) {
        double dw = w(m)[i] - w(m)[i + 1];
        z[i] = engaged(m)[i] != 0.0 ? capacity(m, i) - fabs(spring_torque(m, i)) + HYSTERESIS : 1.0;
        z[N_COUPLING + i] = engaged(m)[i] != 0.0 ? 1.0 : direction(m)[i] * dw + HYSTERESIS;
    }
    for (int j = 0; j < N_COUPLING; j++) {
        int i = 2 * (j / 2) + 1, flank = j % 2 ? -1 : 1;  /* the upper flank +lash, the lower -lash */
        double gap = deflection(m, i) - flank * r[OFF_lash], side = contact(m)[j / 2];
        z[2 * N_COUPLING + j] = gap + (side == flank ? flank : -flank) * HYSTERESIS;
    }
    z[24] = w(m)[N_MASS - 1] - r[OFF_w_max] + (r[OFF_braking] != 0.0 ? HYSTERESIS : -HYSTERESIS);
    for (size_t n = 0; n < N_EVENT_INDICATORS; n++) r[OFF_z_0 + n] = z[n];
}

void model_event_update(ModelInstance *m, EventUpdate *ev) {
    double *r = m->r;
    ev->values_changed = 0;
    ev->terminate = 0;
    for (int j = 0; j < N_COUPLING / 2; j++) {  /* the gears' contact sides first: the springs use them */
        double delta = deflection(m, 2 * j + 1);
        contact(m)[j] = delta > r[OFF_lash] ? 1.0 : delta < -r[OFF_lash] ? -1.0 : 0.0;
    }
    for (int i = 0; i < N_COUPLING; i++) {
        double dw = w(m)[i] - w(m)[i + 1];
        if (engaged(m)[i] != 0.0) {
            double tau = spring_torque(m, i);
            if (fabs(tau) > capacity(m, i)) {  /* breaks loose, slipping the way the two sides move apart */
                engaged(m)[i] = 0.0;
                direction(m)[i] = dw != 0.0 ? (dw > 0.0 ? 1.0 : -1.0) : (tau > 0.0 ? 1.0 : -1.0);
                r[OFF_slips] += 1.0;
            }
        } else if (direction(m)[i] * dw <= 0.0) {  /* the two sides turn together again: it sticks */
            double e = (r[OFF_mu] * capacity(m, i) * direction(m)[i] - r[OFF_d] * dw) / r[OFF_k];
            double delta = e;
            if (has_lash(i)) {
                double side = e > 0.0 ? 1.0 : -1.0;
                delta = e + side * r[OFF_lash];
                contact(m)[i / 2] = side;
            }
            theta0(m)[i] = phi(m)[i] - phi(m)[i + 1] - delta;
            engaged(m)[i] = 1.0;
        }
    }
    r[OFF_braking] = w(m)[N_MASS - 1] > r[OFF_w_max];
}

int model_step_event(ModelInstance *m) { (void)m; return 0; }

void model_outputs(ModelInstance *m) {
    double dx[2 * N_MASS], z[25];
    m->r[OFF_y] = m->r[OFF_w_8];
    model_derivatives(m, dx);
    model_event_indicators(m, z);
}

int model_do_step(ModelInstance *m, double t, double h) { return event_do_step(m, t, h, (int)m->r[OFF_substeps]); }
