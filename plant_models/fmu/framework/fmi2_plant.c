/* FMI 2.0 co-simulation and model exchange on top of model.h (written for esn-fmu). */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

typedef struct {
    ModelInstance model;
    const fmi2CallbackFunctions *callbacks;
    char *name;
    int logging;
} Fmi2Instance;

static void fmi2_log(ModelInstance *m, int status, const char *category, const char *message) {
    Fmi2Instance *inst = (Fmi2Instance *)m->framework;
    if (inst->callbacks && inst->callbacks->logger) {
        /* the message is the format string: Python loggers (ctypes callbacks) cannot expand varargs,
           and our messages contain no '%' */
        inst->callbacks->logger(inst->callbacks->componentEnvironment, inst->name, (fmi2Status)status, category,
                                message);
    }
}

static fmi2Status to_fmi2(int status) {
    switch (status) {
        case MODEL_OK: return fmi2OK;
        case MODEL_WARNING: return fmi2Warning;
        case MODEL_DISCARD: return fmi2Discard;
        default: return fmi2Error;
    }
}

static fmi2Status fail(Fmi2Instance *inst, const char *what) {
    if (inst) fmi2_log(&inst->model, fmi2Error, "logStatusError", what);
    return fmi2Error;
}

void fmi2FreeInstance(fmi2Component c);

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories; (void)categories;
    ((Fmi2Instance *)c)->logging = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)visible;
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "wrong GUID");
        return NULL;
    }
    Fmi2Instance *inst = (Fmi2Instance *)calloc(1, sizeof(Fmi2Instance));
    if (!inst) return NULL;
    inst->model.r = (double *)calloc(N_REALS, sizeof(double));
    inst->name = copy_string(instanceName ? instanceName : "instance");
    inst->callbacks = functions;
    inst->logging = loggingOn;
    inst->model.is_model_exchange = fmuType == fmi2ModelExchange;
    inst->model.log = fmi2_log;
    inst->model.framework = inst;
    inst->model.name = inst->name;
    inst->model.resource_dir = path_of_uri(fmuResourceLocation);
    if (model_instantiate(&inst->model) != MODEL_OK || model_reset(&inst->model) != MODEL_OK) {
        fmi2FreeInstance(inst);
        return NULL;
    }
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Fmi2Instance *inst = (Fmi2Instance *)c;
    if (!inst) return;
    model_free(&inst->model);
    free(inst->model.resource_dir);
    free_strings(&inst->model);
    free(inst->model.r);
    free(inst->name);
    free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ((Fmi2Instance *)c)->model.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Fmi2Instance *inst = (Fmi2Instance *)c;
    inst->model.steps = 0;
    inst->model.initialized = 1;
    if (!inst->model.is_model_exchange) initial_event_update(&inst->model); /* an importer does it for ME */
    model_outputs(&inst->model);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { ((Fmi2Instance *)c)->model.terminated = 1; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) { return to_fmi2(model_reset(&((Fmi2Instance *)c)->model)); }

/* FMI 2 sees Float32 as Real, and enumerations as Integer */
#define REAL_TYPES (TYPES(VT_FLOAT64) | TYPES(VT_FLOAT32))
#define INTEGER_TYPES (TYPES(VT_INT32) | TYPES(VT_ENUM))

static fmi2Status get_as(fmi2Component c, unsigned types, const fmi2ValueReference vr[], size_t nvr, double *tmp) {
    return to_fmi2(get_numbers(&((Fmi2Instance *)c)->model, types, vr, nvr, tmp, nvr));
}

#define TYPED(Name, T, types)                                                                              \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[]) {     \
        double *tmp = (double *)calloc(nvr ? nvr : 1, sizeof(double));                                    \
        fmi2Status status = get_as(c, types, vr, nvr, tmp);                                               \
        for (size_t i = 0; status == fmi2OK && i < nvr; i++) value[i] = (T)tmp[i];                        \
        free(tmp);                                                                                         \
        return status;                                                                                     \
    }                                                                                                      \
    fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const T value[]) { \
        double *tmp = (double *)calloc(nvr ? nvr : 1, sizeof(double));                                    \
        for (size_t i = 0; i < nvr; i++) tmp[i] = (double)value[i];                                       \
        fmi2Status status = to_fmi2(set_numbers(&((Fmi2Instance *)c)->model, types, vr, nvr, tmp, nvr));  \
        free(tmp);                                                                                         \
        return status;                                                                                     \
    }

TYPED(Real, fmi2Real, REAL_TYPES)
TYPED(Integer, fmi2Integer, INTEGER_TYPES)
TYPED(Boolean, fmi2Boolean, TYPES(VT_BOOLEAN))

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    return to_fmi2(get_strings(&((Fmi2Instance *)c)->model, vr, nvr, value, nvr));
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    return to_fmi2(set_strings(&((Fmi2Instance *)c)->model, vr, nvr, value, nvr));
}

#define UNSUPPORTED(name) return fail((Fmi2Instance *)c, name " is not supported")

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    return to_fmi2(state_get(&((Fmi2Instance *)c)->model, (FrameworkState **)s));
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    return to_fmi2(state_set(&((Fmi2Instance *)c)->model, (const FrameworkState *)s));
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)c;
    if (s) { state_free((FrameworkState *)*s); *s = NULL; }
    return fmi2OK;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)c; (void)s;
    *n = state_serialized_size();
    return fmi2OK;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    return to_fmi2(state_serialize(&((Fmi2Instance *)c)->model, (const FrameworkState *)s, (unsigned char *)b, n));
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    return to_fmi2(state_deserialize(&((Fmi2Instance *)c)->model, (const unsigned char *)b, n, (FrameworkState **)s));
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; UNSUPPORTED("fmi2GetDirectionalDerivative");
}

/* ---- model exchange ---- */

fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    ModelInstance *m = &((Fmi2Instance *)c)->model;
    EventUpdate ev;
    model_event_update(m, &ev);
    model_outputs(m);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = ev.terminate ? fmi2True : fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = ev.values_changed ? fmi2True : fmi2False;
    info->nextEventTimeDefined = m->has_next_event ? fmi2True : fmi2False;
    info->nextEventTime = m->next_event_time;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = model_step_event(&((Fmi2Instance *)c)->model) ? fmi2True : fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ((Fmi2Instance *)c)->model.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    if (nx != N_STATES) return fail((Fmi2Instance *)c, "fmi2SetContinuousStates: wrong number of states");
    model_set_states(&((Fmi2Instance *)c)->model, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    if (nx != N_STATES) return fail((Fmi2Instance *)c, "fmi2GetDerivatives: wrong number of states");
    model_derivatives(&((Fmi2Instance *)c)->model, dx);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    if (nz != N_EVENT_INDICATORS) return fail((Fmi2Instance *)c, "fmi2GetEventIndicators: wrong number of indicators");
    model_event_indicators(&((Fmi2Instance *)c)->model, z);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    if (nx != N_STATES) return fail((Fmi2Instance *)c, "fmi2GetContinuousStates: wrong number of states");
    model_get_states(&((Fmi2Instance *)c)->model, x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    (void)c;
    for (size_t i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* ---- co-simulation ---- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value; UNSUPPORTED("fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value; UNSUPPORTED("fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    Fmi2Instance *inst = (Fmi2Instance *)c;
    return to_fmi2(framework_do_step(&inst->model, currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component c) { UNSUPPORTED("fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value; UNSUPPORTED("fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    (void)s; (void)value; UNSUPPORTED("fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value; UNSUPPORTED("fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value; UNSUPPORTED("fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value; UNSUPPORTED("fmi2GetStringStatus");
}
