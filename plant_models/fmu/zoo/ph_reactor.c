/* pH neutralisation (a titration curve): a stirred tank of volume V fed with strong acid (F_a, c_a)
 * and a base stream u of NaOH (c_b) buffered with NaHCO3 (c_buf).  x = [Na+] - [Cl-] and the total
 * carbonate w (mol/L) are the states:
 *   V dx/dt = (c_b + c_buf) u - c_a F_a - (F_a + u) x,   V dw/dt = c_buf u - (F_a + u) w
 * and [H+] solves the charge balance [H+] + x = Kw/[H+] + w Ka/(Ka + [H+]); y = pH = -log10 [H+]
 *   [L/min, pH] */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_x, OFF_w
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r, u = r[OFF_u] > 0.0 ? r[OFF_u] : 0.0, out = r[OFF_F_a] + u;
    dx[0] = ((r[OFF_c_b] + r[OFF_c_buf]) * u - r[OFF_c_a] * r[OFF_F_a] - out * r[OFF_x]) / r[OFF_V];
    dx[1] = (r[OFF_c_buf] * u - out * r[OFF_w]) / r[OFF_V];
}

/* the charge balance's excess at pH p: it falls as p rises, so bisection finds its root */
static double excess(double p, double x, double w, double ka) {
    const double kw = 1e-14;
    double h = pow(10.0, -p);
    return h + x - kw / h - w * ka / (ka + h);
}

static void zoo_outputs(ModelInstance *m) {
    double lo = -1.0, hi = 15.0, x = m->r[OFF_x], w = m->r[OFF_w], ka = pow(10.0, -m->r[OFF_pKa]);
    for (int i = 0; i < 60; i++) {
        double mid = 0.5 * (lo + hi);
        if (excess(mid, x, w, ka) > 0.0) lo = mid; else hi = mid;
    }
    m->r[OFF_y] = 0.5 * (lo + hi);
}
int model_do_step(ModelInstance *m, double t, double h) { (void)t; return zoo_integrate(m, h); }
