/* Helpers shared by the FMI 2 and FMI 3 frameworks. */
#include <stdlib.h>
#include <string.h>

#include "model.h"

const VariableInfo *find_variable(unsigned int vr) {
    for (size_t i = 0; i < N_VARIABLES; i++) {
        if (VARIABLES[i].vr == vr) return &VARIABLES[i];
    }
    return NULL;
}

void model_reset(ModelInstance *m) {
    memcpy(m->r, START_VALUES, N_REALS * sizeof(double));
    m->steps = 0;
    m->time = 0.0;
    model_outputs(m);
}

/* Continuous models: one classical Runge-Kutta 4 step of size h on the states. */
void rk4_step(ModelInstance *m, double h) {
    double x[16], k1[16], k2[16], k3[16], k4[16], x0[16];
    size_t n = N_STATES;
    model_get_states(m, x0);
    model_derivatives(m, k1);
    for (size_t i = 0; i < n; i++) x[i] = x0[i] + 0.5 * h * k1[i];
    model_set_states(m, x);
    model_derivatives(m, k2);
    for (size_t i = 0; i < n; i++) x[i] = x0[i] + 0.5 * h * k2[i];
    model_set_states(m, x);
    model_derivatives(m, k3);
    for (size_t i = 0; i < n; i++) x[i] = x0[i] + h * k3[i];
    model_set_states(m, x);
    model_derivatives(m, k4);
    for (size_t i = 0; i < n; i++) x[i] = x0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    model_set_states(m, x);
}

char *copy_string(const char *s) {
    size_t n = strlen(s) + 1;
    char *out = (char *)malloc(n);
    if (out) memcpy(out, s, n);
    return out;
}
