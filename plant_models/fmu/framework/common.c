/* Helpers shared by the FMI 2 and FMI 3 frameworks. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

const VariableInfo *find_variable(unsigned int vr) {
    for (size_t i = 0; i < N_VARIABLES; i++) {
        if (VARIABLES[i].vr == vr) return &VARIABLES[i];
    }
    return NULL;
}

void free_strings(ModelInstance *m) {
    if (!m->strings) return;
    for (size_t i = 0; i < N_STRINGS; i++) free(m->strings[i]);
    free(m->strings);
    m->strings = NULL;
}

void model_reset(ModelInstance *m) {
    free_strings(m);
    m->strings = (char **)calloc(N_STRINGS ? N_STRINGS : 1, sizeof(char *));
    for (size_t i = 0; i < N_STRINGS; i++) m->strings[i] = copy_string(START_STRINGS[i]);
    memcpy(m->r, START_VALUES, N_REALS * sizeof(double));
    m->steps = 0;
    m->time = 0.0;
    m->mode = 0;
    m->has_next_event = 0;
    m->next_event_time = 0.0;
    model_outputs(m);
}

/* Co-simulation: the event update FMI's model exchange does after initialisation. */
void initial_event_update(ModelInstance *m) {
    EventUpdate ev;
    model_event_update(m, &ev);
}

#define MAX_Z 64  /* the most states and event indicators a model here has room for */

static int crossed(const double *z0, const double *z1, size_t n) {
    for (size_t i = 0; i < n; i++) {
        if ((z0[i] > 0.0) != (z1[i] > 0.0)) return 1;
    }
    return 0;
}

/* Co-simulation of a model with events over [t, t + h]: classical Runge-Kutta 4 in `substeps`
 * steps, each cut short at the next time event; a sign change of an event indicator over a step
 * is located by bisection on the step length (to 1e-13 of the time scale) and the model's event
 * update runs there, as it does after a time event and when model_step_event asks for one. */
int event_do_step(ModelInstance *m, double t, double h, int substeps) {
    const double t_end = t + h;
    const double tiny = 1e-13 * fmax(1.0, fabs(t_end));
    const double dt = h / (substeps < 1 ? 1 : substeps);
    double x0[MAX_Z], z0[MAX_Z], z1[MAX_Z];
    size_t nz = N_EVENT_INDICATORS;
    if (nz > MAX_Z || N_STATES > MAX_Z) return MODEL_ERROR;
    m->time = t;
    while (t_end - m->time > tiny) {
        const double t0 = m->time;
        double step = fmin(dt, t_end - t0);
        int event = 0;
        if (m->has_next_event && m->next_event_time <= t0 + step + tiny) {
            step = m->next_event_time - t0;
            event = 1;
        }
        if (step > 0.0) {
            model_get_states(m, x0);
            model_event_indicators(m, z0);
            rk4_step(m, step);
            m->time = t0 + step;
            model_event_indicators(m, z1);
            if (crossed(z0, z1, nz)) {
                double lo = 0.0, hi = step;
                while (hi - lo > tiny) {
                    double mid = 0.5 * (lo + hi);
                    model_set_states(m, x0);
                    rk4_step(m, mid);
                    model_event_indicators(m, z1);
                    if (crossed(z0, z1, nz)) hi = mid; else lo = mid;
                }
                model_set_states(m, x0);
                rk4_step(m, hi);
                m->time = t0 + hi;
                event = 1;
            }
        }
        if (event || model_step_event(m)) {
            EventUpdate ev;
            model_event_update(m, &ev);
            if (ev.terminate) {
                m->log(m, MODEL_ERROR, "logStatusError", "the model asked to terminate the simulation");
                return MODEL_ERROR;
            }
        }
        model_get_states(m, x0);
        for (size_t i = 0; i < N_STATES; i++) {
            if (!isfinite(x0[i])) return MODEL_ERROR;
        }
    }
    m->time = t_end;
    return MODEL_OK;
}

/* Continuous models: one classical Runge-Kutta 4 step of size h on the states (at most MAX_Z, which
 * event_do_step checks). */
void rk4_step(ModelInstance *m, double h) {
    double x[MAX_Z], k1[MAX_Z], k2[MAX_Z], k3[MAX_Z], k4[MAX_Z], x0[MAX_Z];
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

static int refuse(ModelInstance *m, const char *what) {
    m->log(m, MODEL_ERROR, "logStatusError", what);
    return MODEL_ERROR;
}

/* Values of the variables `vr` (arrays flattened) as doubles; the variables must be of the types in
 * `types`.  TIME_VR (FMI 3's independent variable) reads the time. */
int get_numbers(ModelInstance *m, unsigned types, const unsigned int *vr, size_t nvr, double *out, size_t nout) {
    size_t k = 0;
    model_outputs(m);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == TIME_VR && (types & TYPES(VT_FLOAT64)) && k < nout) {
            out[k++] = m->time;
            continue;
        }
        const VariableInfo *v = find_variable(vr[i]);
        if (!v) return refuse(m, "get: unknown value reference");
        if (!(types & TYPES(v->type))) return refuse(m, "get: the variable has another type");
        if (k + v->count > nout) return refuse(m, "get: too few values");
        for (size_t j = 0; j < v->count; j++) out[k++] = m->r[v->offset + j];
    }
    return MODEL_OK;
}

int set_numbers(ModelInstance *m, unsigned types, const unsigned int *vr, size_t nvr, const double *in, size_t nin) {
    size_t k = 0;
    for (size_t i = 0; i < nvr; i++) {
        const VariableInfo *v = find_variable(vr[i]);
        if (!v) return refuse(m, "set: unknown value reference");
        if (!(types & TYPES(v->type))) return refuse(m, "set: the variable has another type");
        if (!v->settable) return refuse(m, "set: the variable cannot be set");
        if (k + v->count > nin) return refuse(m, "set: too few values");
        for (size_t j = 0; j < v->count; j++) m->r[v->offset + j] = in[k++];
    }
    return MODEL_OK;
}

int get_strings(ModelInstance *m, const unsigned int *vr, size_t nvr, const char **out, size_t nout) {
    if (nvr > nout) return refuse(m, "get: too few values");
    for (size_t i = 0; i < nvr; i++) {
        const VariableInfo *v = find_variable(vr[i]);
        if (!v || v->type != VT_STRING) return refuse(m, "get: not a String variable");
        out[i] = m->strings[v->offset];
    }
    return MODEL_OK;
}

int set_strings(ModelInstance *m, const unsigned int *vr, size_t nvr, const char *const *in, size_t nin) {
    if (nvr > nin) return refuse(m, "set: too few values");
    for (size_t i = 0; i < nvr; i++) {
        const VariableInfo *v = find_variable(vr[i]);
        if (!v || v->type != VT_STRING) return refuse(m, "set: not a String variable");
        if (!v->settable) return refuse(m, "set: the variable cannot be set");
        free(m->strings[v->offset]);
        m->strings[v->offset] = copy_string(in[i] ? in[i] : "");
    }
    return MODEL_OK;
}
