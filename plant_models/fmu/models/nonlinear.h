/* The paper's plant family (sections 3.1-3.2), one sample:
 *   c y_{k+1}^3 = y_k^a / (b + y_{k-1}^6) + (g tanh u_k)^q
 * with c[] = {c, a, b, g, q}; shared by nonlinear_plant.c and scaled_plant.c. */
#ifndef ESN_FMU_NONLINEAR_H
#define ESN_FMU_NONLINEAR_H

#include <math.h>

static double nonlinear_next(const double *c, double y, double y_prev, double u) {
    double rhs = pow(y, c[1]) / (c[2] + pow(y_prev, 6.0)) + pow(c[3] * tanh(u), c[4]);
    return cbrt(rhs / c[0]);
}

#endif
