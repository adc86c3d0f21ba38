/* pH neutralisation (a titration curve): a stirred tank of volume V fed with strong acid (F_a, c_a)
 * and strong base (u, c_b); x is the net strong-ion concentration [Na+] - [Cl-] (mol/L)
 *   V dx/dt = c_b u - c_a F_a - (F_a + u) x
 *   [H+] from the charge balance [H+] - Kw/[H+] + x = 0,   y = pH = -log10 [H+]   [L/min, pH] */
#include "model.h"
#include "variables.h"
#define ZOO_STATES OFF_x
#include "zoo.h"

static void zoo_derivatives(ModelInstance *m, double *dx) {
    double *r = m->r, u = r[OFF_u] > 0.0 ? r[OFF_u] : 0.0;
    dx[0] = (r[OFF_c_b] * u - r[OFF_c_a] * r[OFF_F_a] - (r[OFF_F_a] + u) * r[OFF_x]) / r[OFF_V];
}
static void zoo_outputs(ModelInstance *m) {
    const double kw = 1e-14, x = m->r[OFF_x];
    double hplus = x <= 0.0 ? (-x + sqrt(x * x + 4.0 * kw)) / 2.0 : 2.0 * kw / (x + sqrt(x * x + 4.0 * kw));
    m->r[OFF_y] = -log10(hplus);
}
int model_do_step(ModelInstance *m, double t, double h) { (void)t; return zoo_integrate(m, h); }
