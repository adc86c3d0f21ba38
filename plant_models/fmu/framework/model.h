/* The interface between the FMI framework (fmi2_plant.c / fmi3_plant.c) and one plant model.
 *
 * A model keeps every variable as a double in `r[]` at a fixed offset (the generated
 * `variables.h` names the offsets and maps each value reference to an offset and a length,
 * so FMI 3 arrays and FMI 2 scalars share one layout).  Discrete-time plants implement
 * model_do_step; continuous-time plants implement model_derivatives (and model_do_step
 * integrates them for co-simulation).
 */
#ifndef ESN_FMU_MODEL_H
#define ESN_FMU_MODEL_H

#include <stddef.h>

#define MODEL_OK 0
#define MODEL_WARNING 1
#define MODEL_DISCARD 2
#define MODEL_ERROR 3

/* Variable types.  Numbers, Booleans and enumerations are kept as doubles in r[]; strings in
 * strings[] (at `offset`, a string slot).  FMI 2 and 1 see FLOAT32 as Real. */
enum { VT_FLOAT64 = 0, VT_FLOAT32 = 1, VT_INT32 = 2, VT_BOOLEAN = 3, VT_ENUM = 4, VT_STRING = 5 };

/* Who may set a variable, and when (FMI's causality and variability). */
enum { SET_NEVER = 0, SET_INPUT = 1, SET_TUNABLE = 2, SET_FIXED = 3 /* until initialisation ends */ };

typedef struct {
    unsigned int vr;  /* value reference */
    size_t offset;    /* first element in r[] (strings: the slot in strings[]) */
    size_t count;     /* number of elements (1 for scalars) */
    int settable;     /* SET_...: inputs, tunable parameters, fixed parameters (before the end of
                         initialisation only) */
    int type;         /* VT_... */
    double min, max;  /* a parameter's declared range, which a set value must lie in */
    int finite;       /* a set value must be a finite number (the exported controller's inputs) */
} VariableInfo;

typedef struct ModelInstance {
    double *r;        /* every variable, N_REALS doubles (the first N_START have start values; the
                         rest, a model's own storage, start at zero) */
    char **strings;   /* the String variables, N_STRINGS copies */
    long steps;       /* communication steps taken since initialisation */
    double time;
    int is_model_exchange;
    const char *name; /* the instance name given by the importer */
    void (*log)(struct ModelInstance *m, int status, const char *category, const char *message);
    void *framework;  /* owned by the framework */
    int mode;         /* a discrete state models may use (a switch that is on or off) */
    int has_next_event;     /* the model has a time event at next_event_time */
    double next_event_time;
    char *resource_dir;     /* the FMU's resources/ folder as a native path ending in '/' (NULL if
                               the importer gave none) */
    void *model_data;       /* owned by the model (models with a lifecycle, below) */
    int initialized;        /* initialisation mode has been left (since the last reset) */
    int terminated;         /* terminate was called (since the last reset) */
} ModelInstance;

/* What one event update did (FMI's newDiscreteStates / updateDiscreteStates results). */
typedef struct {
    int values_changed;  /* continuous states were changed (re-initialise the integrator) */
    int terminate;       /* the model asks to stop the simulation */
} EventUpdate;

/* provided by the model */
extern const size_t N_REALS;
extern const size_t N_START;
extern const size_t N_STATES;
extern const char *MODEL_GUID;
extern const double START_VALUES[];
int model_do_step(ModelInstance *m, double t, double h);
void model_get_states(const ModelInstance *m, double *x);
void model_set_states(ModelInstance *m, const double *x);
void model_derivatives(ModelInstance *m, double *dx);
void model_outputs(ModelInstance *m);

/* Events.  The indicators z are continuous between events; a sign change is a state event.
 * model_event_update runs in event mode (after initialisation, at time, state, step and input
 * events): it sets discrete states from the current continuous state and time, may change
 * continuous states, and sets m->next_event_time.  model_step_event asks for event mode after
 * an integrator step.  Event-free models use NO_EVENTS. */
void model_event_indicators(ModelInstance *m, double *z);
void model_event_update(ModelInstance *m, EventUpdate *ev);
int model_step_event(ModelInstance *m);

#define NO_EVENTS \
    void model_event_indicators(ModelInstance *m, double *z) { (void)m; (void)z; } \
    void model_event_update(ModelInstance *m, EventUpdate *ev) { (void)m; ev->values_changed = 0; ev->terminate = 0; } \
    int model_step_event(ModelInstance *m) { (void)m; return 0; }

/* A model's lifecycle.  model_instantiate runs once, after the instance is made and before its
 * first reset: it may read its resources (m->resource_dir) and keep what it read in
 * m->model_data; anything but MODEL_OK fails the instantiation (after the model has logged why).
 * model_restart runs after every reset (instantiation included): it puts the model's own storage
 * (r[N_START..]) back to its start.  model_free runs before the instance is freed.  The generated
 * variables.h defines all three as doing nothing for a model without a lifecycle (FmuModel's
 * `lifecycle`). */
int model_instantiate(ModelInstance *m);
int model_restart(ModelInstance *m);
void model_free(ModelInstance *m);

/* provided by the generated variables.h */
extern const size_t N_EVENT_INDICATORS;
extern const size_t N_STRINGS;
extern const char *START_STRINGS[];
extern const VariableInfo VARIABLES[];
extern const size_t N_VARIABLES;
extern const unsigned int TIME_VR;

/* helpers shared by both frameworks */
const VariableInfo *find_variable(unsigned int vr);
int model_reset(ModelInstance *m);
/* One co-simulation communication step from t to t + h, as every FMI version's doStep takes it:
 * refused (an error, nothing changed) before initialisation has ended, after terminate, at a time
 * or step that is not a finite number, a negative step, or a t before the instance's time; else
 * model_do_step, then the time, the step count and the outputs advance. */
int framework_do_step(ModelInstance *m, double t, double h);
/* The whole instance (r[], time, steps, mode, next event) as an FMU state, for FMI's get/set and
 * (de)serialize FMU state; models with String variables have none (state_get refuses). */
typedef struct FrameworkState FrameworkState;
int state_get(ModelInstance *m, FrameworkState **state);
int state_set(ModelInstance *m, const FrameworkState *state);
void state_free(FrameworkState *state);
size_t state_serialized_size(void);
int state_serialize(ModelInstance *m, const FrameworkState *state, unsigned char *bytes, size_t size);
int state_deserialize(ModelInstance *m, const unsigned char *bytes, size_t size, FrameworkState **state);
/* The native path of an FMI 2 resource location (a file: URI), ending in '/'; NULL if it is not
 * one (malloc'd). */
char *path_of_uri(const char *uri);
char *copy_string(const char *s);
void free_strings(ModelInstance *m);
/* typed access for the frameworks: values as doubles; `types` is a bit set of VT_... accepted */
int get_numbers(ModelInstance *m, unsigned types, const unsigned int *vr, size_t nvr, double *out, size_t nout);
int set_numbers(ModelInstance *m, unsigned types, const unsigned int *vr, size_t nvr, const double *in, size_t nin);
int get_strings(ModelInstance *m, const unsigned int *vr, size_t nvr, const char **out, size_t nout);
int set_strings(ModelInstance *m, const unsigned int *vr, size_t nvr, const char *const *in, size_t nin);
#define TYPES(a) (1u << (a))
void rk4_step(ModelInstance *m, double h);
void initial_event_update(ModelInstance *m);
int event_do_step(ModelInstance *m, double t, double h, int substeps);

#endif
