/* FMI 1.0 co-simulation and model exchange on top of model.h (written for esn-fmu).
 *
 * FMI 1.0 prefixes every function with the model identifier (tank_fmiDoStep); the build passes
 * -DMODEL_IDENTIFIER=<name>.  One library exports both the slave and the model functions; the
 * model description says which interface the FMU offers.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi1Functions.h"
#include "model.h"

#define PASTE2(a, b) a##_##b
#define PASTE(a, b) PASTE2(a, b)
#define FMI1(name) PASTE(MODEL_IDENTIFIER, name)
#define EXPORT __attribute__((visibility("default")))

typedef struct {
    ModelInstance model;
    fmi1CallbackFunctions callbacks;
    char *name;
    int initialised;
} Fmi1Instance;

#define INST ((Fmi1Instance *)c)

static void fmi1_log(ModelInstance *m, int status, const char *category, const char *message) {
    Fmi1Instance *inst = (Fmi1Instance *)m->framework;
    /* the message is the format string: our messages contain no '%' */
    if (inst->callbacks.logger) inst->callbacks.logger(inst, inst->name, (fmi1Status)status, category, message);
}

static fmi1Status to_fmi1(int status) {
    switch (status) {
        case MODEL_OK: return fmi1OK;
        case MODEL_WARNING: return fmi1Warning;
        case MODEL_DISCARD: return fmi1Discard;
        default: return fmi1Error;
    }
}

static Fmi1Instance *instantiate(fmi1String instanceName, fmi1String guid, fmi1CallbackFunctions functions, int me) {
    if (!guid || strcmp(guid, MODEL_GUID) != 0) {
        if (functions.logger) functions.logger(NULL, instanceName, fmi1Error, "error", "wrong GUID");
        return NULL;
    }
    Fmi1Instance *inst = (Fmi1Instance *)calloc(1, sizeof(Fmi1Instance));
    if (!inst) return NULL;
    inst->model.r = (double *)calloc(N_REALS, sizeof(double));
    inst->name = copy_string(instanceName ? instanceName : "instance");
    inst->callbacks = functions;
    inst->model.is_model_exchange = me;
    inst->model.log = fmi1_log;
    inst->model.framework = inst;
    inst->model.name = inst->name;
    model_reset(&inst->model);
    return inst;
}

static void free_instance(fmi1Component c) {
    if (!c) return;
    free_strings(&INST->model);
    free(INST->model.r);
    free(INST->name);
    free(INST);
}

/* ---- common ---- */

EXPORT const char *FMI1(fmiGetVersion)(void) { return "1.0"; }
EXPORT fmi1Status FMI1(fmiSetDebugLogging)(fmi1Component c, fmi1Boolean loggingOn) { (void)c; (void)loggingOn; return fmi1OK; }

#define REAL_TYPES (TYPES(VT_FLOAT64) | TYPES(VT_FLOAT32))
#define INTEGER_TYPES (TYPES(VT_INT32) | TYPES(VT_ENUM))

#define TYPED(Name, T, types)                                                                                    \
    EXPORT fmi1Status FMI1(fmiGet##Name)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, T value[]) { \
        double *tmp = (double *)calloc(nvr ? nvr : 1, sizeof(double));                                          \
        int status = get_numbers(&INST->model, types, vr, nvr, tmp, nvr);                                      \
        for (size_t i = 0; status == MODEL_OK && i < nvr; i++) value[i] = (T)tmp[i];                           \
        free(tmp);                                                                                               \
        return to_fmi1(status);                                                                                  \
    }                                                                                                            \
    EXPORT fmi1Status FMI1(fmiSet##Name)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,            \
                                         const T value[]) {                                                     \
        double *tmp = (double *)calloc(nvr ? nvr : 1, sizeof(double));                                          \
        for (size_t i = 0; i < nvr; i++) tmp[i] = (double)value[i];                                             \
        int status = set_numbers(&INST->model, types, vr, nvr, tmp, nvr);                                       \
        free(tmp);                                                                                               \
        return to_fmi1(status);                                                                                  \
    }

TYPED(Real, fmi1Real, REAL_TYPES)
TYPED(Integer, fmi1Integer, INTEGER_TYPES)
TYPED(Boolean, fmi1Boolean, TYPES(VT_BOOLEAN))

EXPORT fmi1Status FMI1(fmiGetString)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, fmi1String value[]) {
    return to_fmi1(get_strings(&INST->model, vr, nvr, value, nvr));
}
EXPORT fmi1Status FMI1(fmiSetString)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,
                                     const fmi1String value[]) {
    return to_fmi1(set_strings(&INST->model, vr, nvr, value, nvr));
}

/* ---- model exchange ---- */

EXPORT const char *FMI1(fmiGetModelTypesPlatform)(void) { return "standard32"; }

EXPORT fmi1Component FMI1(fmiInstantiateModel)(fmi1String instanceName, fmi1String GUID,
                                               fmi1CallbackFunctions functions, fmi1Boolean loggingOn) {
    (void)loggingOn;
    return instantiate(instanceName, GUID, functions, 1);
}

EXPORT void FMI1(fmiFreeModelInstance)(fmi1Component c) { free_instance(c); }

EXPORT fmi1Status FMI1(fmiSetTime)(fmi1Component c, fmi1Real time) { INST->model.time = time; return fmi1OK; }

EXPORT fmi1Status FMI1(fmiSetContinuousStates)(fmi1Component c, const fmi1Real x[], size_t nx) {
    if (nx != N_STATES) return to_fmi1(MODEL_ERROR);
    model_set_states(&INST->model, x);
    return fmi1OK;
}

EXPORT fmi1Status FMI1(fmiCompletedIntegratorStep)(fmi1Component c, fmi1Boolean *callEventUpdate) {
    *callEventUpdate = model_step_event(&INST->model) ? fmi1True : fmi1False;
    return fmi1OK;
}

/* one event update of the model, reported as FMI 1.0's event info */
static fmi1Status event_update(ModelInstance *m, fmi1EventInfo *info) {
    EventUpdate ev;
    model_event_update(m, &ev);
    model_outputs(m);
    info->iterationConverged = fmi1True;
    info->stateValueReferencesChanged = fmi1False;
    info->stateValuesChanged = ev.values_changed ? fmi1True : fmi1False;
    info->terminateSimulation = ev.terminate ? fmi1True : fmi1False;
    info->upcomingTimeEvent = m->has_next_event ? fmi1True : fmi1False;
    info->nextEventTime = m->next_event_time;
    return fmi1OK;
}

EXPORT fmi1Status FMI1(fmiInitialize)(fmi1Component c, fmi1Boolean toleranceControlled, fmi1Real relativeTolerance,
                                      fmi1EventInfo *eventInfo) {
    (void)toleranceControlled; (void)relativeTolerance;
    INST->model.steps = 0;
    INST->model.initialized = 1;
    INST->initialised = 1;
    return event_update(&INST->model, eventInfo); /* FMI 1.0's initialisation includes the first event update */
}

EXPORT fmi1Status FMI1(fmiGetDerivatives)(fmi1Component c, fmi1Real derivatives[], size_t nx) {
    if (nx != N_STATES) return to_fmi1(MODEL_ERROR);
    model_derivatives(&INST->model, derivatives);
    return fmi1OK;
}

EXPORT fmi1Status FMI1(fmiGetEventIndicators)(fmi1Component c, fmi1Real eventIndicators[], size_t ni) {
    if (ni != N_EVENT_INDICATORS) return to_fmi1(MODEL_ERROR);
    model_event_indicators(&INST->model, eventIndicators);
    return fmi1OK;
}

EXPORT fmi1Status FMI1(fmiEventUpdate)(fmi1Component c, fmi1Boolean intermediateResults, fmi1EventInfo *eventInfo) {
    (void)intermediateResults;
    return event_update(&INST->model, eventInfo);
}

EXPORT fmi1Status FMI1(fmiGetContinuousStates)(fmi1Component c, fmi1Real states[], size_t nx) {
    if (nx != N_STATES) return to_fmi1(MODEL_ERROR);
    model_get_states(&INST->model, states);
    return fmi1OK;
}

EXPORT fmi1Status FMI1(fmiGetNominalContinuousStates)(fmi1Component c, fmi1Real x_nominal[], size_t nx) {
    (void)c;
    for (size_t i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi1OK;
}

EXPORT fmi1Status FMI1(fmiGetStateValueReferences)(fmi1Component c, fmi1ValueReference vrx[], size_t nx) {
    (void)c;
    for (size_t i = 0; i < nx; i++) vrx[i] = (fmi1ValueReference)(-1);
    return fmi1OK;
}

EXPORT fmi1Status FMI1(fmiTerminate)(fmi1Component c) { INST->model.terminated = 1; return fmi1OK; }

/* ---- co-simulation ---- */

EXPORT const char *FMI1(fmiGetTypesPlatform)(void) { return "standard32"; }

EXPORT fmi1Component FMI1(fmiInstantiateSlave)(fmi1String instanceName, fmi1String fmuGUID, fmi1String fmuLocation,
                                               fmi1String mimeType, fmi1Real timeout, fmi1Boolean visible,
                                               fmi1Boolean interactive, fmi1CallbackFunctions functions,
                                               fmi1Boolean loggingOn) {
    (void)fmuLocation; (void)mimeType; (void)timeout; (void)visible; (void)interactive; (void)loggingOn;
    return instantiate(instanceName, fmuGUID, functions, 0);
}

EXPORT fmi1Status FMI1(fmiInitializeSlave)(fmi1Component c, fmi1Real tStart, fmi1Boolean StopTimeDefined,
                                           fmi1Real tStop) {
    (void)StopTimeDefined; (void)tStop;
    INST->model.time = tStart;
    INST->model.steps = 0;
    INST->model.initialized = 1;
    initial_event_update(&INST->model);
    model_outputs(&INST->model);
    INST->initialised = 1;
    return fmi1OK;
}

EXPORT fmi1Status FMI1(fmiTerminateSlave)(fmi1Component c) { INST->model.terminated = 1; return fmi1OK; }
EXPORT fmi1Status FMI1(fmiResetSlave)(fmi1Component c) { model_reset(&INST->model); return fmi1OK; }
EXPORT void FMI1(fmiFreeSlaveInstance)(fmi1Component c) { free_instance(c); }

EXPORT fmi1Status FMI1(fmiDoStep)(fmi1Component c, fmi1Real currentCommunicationPoint,
                                  fmi1Real communicationStepSize, fmi1Boolean newStep) {
    (void)newStep;
    return to_fmi1(framework_do_step(&INST->model, currentCommunicationPoint, communicationStepSize));
}

EXPORT fmi1Status FMI1(fmiCancelStep)(fmi1Component c) { (void)c; return fmi1Error; }
EXPORT fmi1Status FMI1(fmiSetRealInputDerivatives)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,
                                                   const fmi1Integer order[], const fmi1Real value[]) {
    (void)c; (void)vr; (void)nvr; (void)order; (void)value; return fmi1Error;
}
EXPORT fmi1Status FMI1(fmiGetRealOutputDerivatives)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,
                                                    const fmi1Integer order[], fmi1Real value[]) {
    (void)c; (void)vr; (void)nvr; (void)order; (void)value; return fmi1Error;
}
EXPORT fmi1Status FMI1(fmiGetStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Status *value) {
    (void)c; (void)s; (void)value; return fmi1Discard;
}
EXPORT fmi1Status FMI1(fmiGetRealStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Real *value) {
    (void)s; *value = INST->model.time; return fmi1OK;
}
EXPORT fmi1Status FMI1(fmiGetIntegerStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Integer *value) {
    (void)c; (void)s; (void)value; return fmi1Discard;
}
EXPORT fmi1Status FMI1(fmiGetBooleanStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Boolean *value) {
    (void)c; (void)s; (void)value; return fmi1Discard;
}
EXPORT fmi1Status FMI1(fmiGetStringStatus)(fmi1Component c, const fmi1StatusKind s, fmi1String *value) {
    (void)c; (void)s; (void)value; return fmi1Discard;
}
