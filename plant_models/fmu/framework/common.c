/* Helpers shared by the FMI 2 and FMI 3 frameworks. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "sha256.h"

static int refuse(ModelInstance *m, const char *what);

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

int model_reset(ModelInstance *m) {
    free_strings(m);
    m->strings = (char **)calloc(N_STRINGS ? N_STRINGS : 1, sizeof(char *));
    for (size_t i = 0; i < N_STRINGS; i++) m->strings[i] = copy_string(START_STRINGS[i]);
    memcpy(m->r, START_VALUES, N_START * sizeof(double));
    memset(m->r + N_START, 0, (N_REALS - N_START) * sizeof(double));
    m->steps = 0;
    m->time = 0.0;
    m->mode = 0;
    m->has_next_event = 0;
    m->next_event_time = 0.0;
    m->initialized = 0;
    m->terminated = 0;
    int status = model_restart(m);
    if (status == MODEL_OK) model_outputs(m);
    return status;
}

/* ---- FMU state: the whole instance ---- */

struct FrameworkState {
    double *r;
    double time, next_event_time;
    long steps;
    int mode, has_next_event, initialized;
};

static const char STATE_MAGIC[8] = {'e', 's', 'n', 'f', 'm', 'u', 'S', '2'};

static FrameworkState *new_state(void) {
    FrameworkState *s = (FrameworkState *)calloc(1, sizeof(FrameworkState));
    if (s && !(s->r = (double *)malloc(N_REALS * sizeof(double)))) {
        free(s);
        s = NULL;
    }
    return s;
}

int state_get(ModelInstance *m, FrameworkState **state) {
    if (N_STRINGS > 0) return refuse(m, "this FMU's state holds strings: it cannot be saved");
    FrameworkState *s = *state ? *state : new_state();
    if (!s) return refuse(m, "no memory for an FMU state");
    memcpy(s->r, m->r, N_REALS * sizeof(double));
    s->time = m->time;
    s->steps = m->steps;
    s->mode = m->mode;
    s->has_next_event = m->has_next_event;
    s->next_event_time = m->next_event_time;
    s->initialized = m->initialized;
    *state = s;
    return MODEL_OK;
}

int state_set(ModelInstance *m, const FrameworkState *s) {
    if (!s) return refuse(m, "no FMU state given");
    memcpy(m->r, s->r, N_REALS * sizeof(double));
    m->time = s->time;
    m->steps = s->steps;
    m->mode = s->mode;
    m->has_next_event = s->has_next_event;
    m->next_event_time = s->next_event_time;
    m->initialized = s->initialized;
    model_outputs(m);
    return MODEL_OK;
}

void state_free(FrameworkState *s) {
    if (!s) return;
    free(s->r);
    free(s);
}

/* magic, the sha256 of MODEL_GUID (which FMU the state is of: an export's GUID is its controller's
 * digest), N_REALS, then time, next_event_time, steps, mode, has_next_event, initialized (as doubles)
 * and r[]; last the sha256 of all that (a state damaged in transit is refused, never used) */
#define STATE_HEAD (sizeof STATE_MAGIC + 64)
size_t state_serialized_size(void) { return STATE_HEAD + (7 + N_REALS) * sizeof(double) + 64; }

int state_serialize(ModelInstance *m, const FrameworkState *s, unsigned char *bytes, size_t size) {
    char hex[65];
    if (!s) return refuse(m, "no FMU state given");
    if (size < state_serialized_size()) return refuse(m, "the buffer is too small for the FMU state");
    double head[7] = {(double)N_REALS, s->time, s->next_event_time, (double)s->steps, (double)s->mode,
                      (double)s->has_next_event, (double)s->initialized};
    memcpy(bytes, STATE_MAGIC, sizeof STATE_MAGIC);
    sha256_hex((const unsigned char *)MODEL_GUID, strlen(MODEL_GUID), hex);
    memcpy(bytes + sizeof STATE_MAGIC, hex, 64);
    memcpy(bytes + STATE_HEAD, head, sizeof head);
    memcpy(bytes + STATE_HEAD + sizeof head, s->r, N_REALS * sizeof(double));
    size_t body = state_serialized_size() - 64;
    sha256_hex(bytes, body, hex);
    memcpy(bytes + body, hex, 64);
    return MODEL_OK;
}

int state_deserialize(ModelInstance *m, const unsigned char *bytes, size_t size, FrameworkState **state) {
    double head[7];
    char hex[65];
    if (!bytes || size != state_serialized_size() || memcmp(bytes, STATE_MAGIC, sizeof STATE_MAGIC) != 0)
        return refuse(m, "the serialized FMU state is not one of this FMU's");
    size_t body = size - 64;
    sha256_hex(bytes, body, hex);
    if (memcmp(bytes + body, hex, 64) != 0)
        return refuse(m, "the serialized FMU state is damaged (its sha256 does not match)");
    sha256_hex((const unsigned char *)MODEL_GUID, strlen(MODEL_GUID), hex);
    if (memcmp(bytes + sizeof STATE_MAGIC, hex, 64) != 0)
        return refuse(m, "the serialized FMU state is of another FMU (another GUID)");
    memcpy(head, bytes + STATE_HEAD, sizeof head);
    if (head[0] != (double)N_REALS) return refuse(m, "the serialized FMU state is not one of this FMU's");
    FrameworkState *s = *state ? *state : new_state();
    if (!s) return refuse(m, "no memory for an FMU state");
    s->time = head[1];
    s->next_event_time = head[2];
    s->steps = (long)head[3];
    s->mode = (int)head[4];
    s->has_next_event = (int)head[5];
    s->initialized = (int)head[6];
    memcpy(s->r, bytes + STATE_HEAD + sizeof head, N_REALS * sizeof(double));
    *state = s;
    return MODEL_OK;
}

/* ---- resources ---- */

static int hex_value(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

char *path_of_uri(const char *uri) {
    if (!uri || strncmp(uri, "file:", 5) != 0) return NULL;
    const char *p = uri + 5;
    if (strncmp(p, "///", 3) == 0) p += 2;                  /* file:///path */
    else if (strncmp(p, "//localhost/", 12) == 0) p += 11;  /* file://localhost/path */
    else if (strncmp(p, "//", 2) == 0) return NULL;         /* another host */
    size_t n = strlen(p);
    char *out = (char *)malloc(n + 2);
    if (!out) return NULL;
    size_t k = 0;
    for (size_t i = 0; i < n; i++) {
        int hi, lo;
        if (p[i] == '%' && i + 2 < n && (hi = hex_value(p[i + 1])) >= 0 && (lo = hex_value(p[i + 2])) >= 0) {
            out[k++] = (char)(hi * 16 + lo);
            i += 2;
        } else {
            out[k++] = p[i];
        }
    }
    if (k == 0 || out[k - 1] != '/') out[k++] = '/';
    out[k] = '\0';
    return out;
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
        if (v->settable == SET_FIXED && m->initialized)
            return refuse(m, "set: a fixed parameter cannot be set after initialisation");
        if (k + v->count > nin) return refuse(m, "set: too few values");
        for (size_t j = 0; j < v->count; j++) {
            double x = in[k + j];
            if (v->finite && !isfinite(x)) return refuse(m, "set: the value is not a finite number");
            if (v->settable >= SET_TUNABLE && !(x >= v->min && x <= v->max))
                return refuse(m, "set: the value is outside the parameter's declared range");
        }
        for (size_t j = 0; j < v->count; j++) m->r[v->offset + j] = in[k++];
    }
    return MODEL_OK;
}

int framework_do_step(ModelInstance *m, double t, double h) {
    if (!m->initialized) return refuse(m, "doStep before initialisation has ended");
    if (m->terminated) return refuse(m, "doStep after terminate");
    if (!isfinite(t) || !isfinite(h) || h < 0.0)
        return refuse(m, "doStep: the communication point and step must be finite, the step >= 0");
    if (t < m->time - 1e-9 * fmax(1.0, fabs(m->time)))
        return refuse(m, "doStep: the communication point is before the instance's time (only an FMU "
                         "state set back goes back)");
    int status = model_do_step(m, t, h);
    if (status <= MODEL_WARNING) {
        m->steps += 1;
        m->time = t + h;
        model_outputs(m);
    }
    return status;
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
