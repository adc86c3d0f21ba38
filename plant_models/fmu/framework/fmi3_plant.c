/* FMI 3.0 co-simulation and model exchange on top of model.h (written for esn-fmu). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model.h"

typedef struct {
    ModelInstance model;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log_message;
    char *name;
    int logging;
} Fmi3Instance;

#define INST ((Fmi3Instance *)instance)

static void fmi3_log(ModelInstance *m, int status, const char *category, const char *message) {
    Fmi3Instance *inst = (Fmi3Instance *)m->framework;
    if (inst->log_message) inst->log_message(inst->env, (fmi3Status)status, category, message);
}

static fmi3Status to_fmi3(int status) {
    switch (status) {
        case MODEL_OK: return fmi3OK;
        case MODEL_WARNING: return fmi3Warning;
        case MODEL_DISCARD: return fmi3Discard;
        default: return fmi3Error;
    }
}

static fmi3Status fail(fmi3Instance instance, const char *what) {
    if (instance) fmi3_log(&INST->model, fmi3Error, "logStatusError", what);
    return fmi3Error;
}

static char *directory_path(const char *path) {
    if (!path || !*path) return NULL;
    size_t n = strlen(path);
    char *out = (char *)malloc(n + 2);
    if (!out) return NULL;
    memcpy(out, path, n + 1);
    if (out[n - 1] != '/' && out[n - 1] != '\\') { out[n] = '/'; out[n + 1] = '\0'; }
    return out;
}

void fmi3FreeInstance(fmi3Instance instance);

static fmi3Instance instantiate(fmi3String instanceName, fmi3String token, fmi3String resourcePath,
                                fmi3Boolean loggingOn, int me, fmi3InstanceEnvironment env,
                                fmi3LogMessageCallback logMessage) {
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        if (logMessage) logMessage(env, fmi3Error, "logStatusError", "wrong instantiation token");
        return NULL;
    }
    Fmi3Instance *inst = (Fmi3Instance *)calloc(1, sizeof(Fmi3Instance));
    if (!inst) return NULL;
    inst->model.r = (double *)calloc(N_REALS, sizeof(double));
    inst->name = copy_string(instanceName ? instanceName : "instance");
    inst->env = env;
    inst->log_message = logMessage;
    inst->logging = loggingOn;
    inst->model.is_model_exchange = me;
    inst->model.log = fmi3_log;
    inst->model.framework = inst;
    inst->model.name = inst->name;
    inst->model.resource_dir = directory_path(resourcePath);
    if (model_instantiate(&inst->model) != MODEL_OK || model_reset(&inst->model) != MODEL_OK) {
        fmi3FreeInstance(inst);
        return NULL;
    }
    return inst;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories; (void)categories;
    INST->logging = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)visible;
    return instantiate(instanceName, instantiationToken, resourcePath, loggingOn, 1, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)visible; (void)eventModeUsed; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    return instantiate(instanceName, instantiationToken, resourcePath, loggingOn, 0, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "scheduled execution is not supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    if (!instance) return;
    model_free(&INST->model);
    free(INST->model.resource_dir);
    free_strings(&INST->model);
    free(INST->model.r);
    free(INST->name);
    free(INST);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    INST->model.time = startTime;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    INST->model.steps = 0;
    INST->model.initialized = 1;
    if (!INST->model.is_model_exchange) initial_event_update(&INST->model); /* an importer does it for ME */
    model_outputs(&INST->model);
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { (void)instance; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance instance) { INST->model.terminated = 1; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance instance) { return to_fmi3(model_reset(&INST->model)); }

#define TYPED(Type, T, types)                                                                              \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, T values[],   \
                             size_t nValues) {                                                              \
        double *tmp = (double *)calloc(nValues ? nValues : 1, sizeof(double));                              \
        int status = get_numbers(&INST->model, types, vr, nvr, tmp, nValues);                               \
        for (size_t i = 0; status == MODEL_OK && i < nValues; i++) values[i] = (T)tmp[i];                  \
        free(tmp);                                                                                          \
        return to_fmi3(status);                                                                             \
    }                                                                                                       \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,              \
                             const T values[], size_t nValues) {                                            \
        double *tmp = (double *)calloc(nValues ? nValues : 1, sizeof(double));                              \
        for (size_t i = 0; i < nValues; i++) tmp[i] = (double)values[i];                                   \
        int status = set_numbers(&INST->model, types, vr, nvr, tmp, nValues);                               \
        free(tmp);                                                                                          \
        return to_fmi3(status);                                                                             \
    }

TYPED(Float64, fmi3Float64, TYPES(VT_FLOAT64))
TYPED(Float32, fmi3Float32, TYPES(VT_FLOAT32))
TYPED(Int32, fmi3Int32, TYPES(VT_INT32))
TYPED(Int64, fmi3Int64, TYPES(VT_ENUM)) /* FMI 3 enumerations are Int64 */
TYPED(Boolean, fmi3Boolean, TYPES(VT_BOOLEAN))
/* the other integer types: no variable has them, so any value reference is refused */
TYPED(Int8, fmi3Int8, 0)
TYPED(UInt8, fmi3UInt8, 0)
TYPED(Int16, fmi3Int16, 0)
TYPED(UInt16, fmi3UInt16, 0)
TYPED(UInt32, fmi3UInt32, 0)
TYPED(UInt64, fmi3UInt64, 0)

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3String values[],
                         size_t nValues) {
    return to_fmi3(get_strings(&INST->model, vr, nvr, values, nValues));
}
fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3String values[],
                         size_t nValues) {
    return to_fmi3(set_strings(&INST->model, vr, nvr, values, nValues));
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return nvr == 0 ? fmi3OK : fail(instance, "fmi3GetBinary: this FMU has no Binary variables");
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return nvr == 0 ? fmi3OK : fail(instance, "fmi3SetBinary: this FMU has no Binary variables");
}
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)vr; (void)values;
    return nvr == 0 ? fmi3OK : fail(instance, "fmi3GetClock: this FMU has no clocks");
}
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    (void)vr; (void)values;
    return nvr == 0 ? fmi3OK : fail(instance, "fmi3SetClock: this FMU has no clocks");
}

#define UNSUPPORTED(name) return fail(instance, name " is not supported")

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies; UNSUPPORTED("fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies; UNSUPPORTED("fmi3GetVariableDependencies");
}
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return to_fmi3(state_get(&INST->model, (FrameworkState **)FMUState));
}
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return to_fmi3(state_set(&INST->model, (const FrameworkState *)FMUState));
}
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)instance;
    if (FMUState) { state_free((FrameworkState *)*FMUState); *FMUState = NULL; }
    return fmi3OK;
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    (void)instance; (void)FMUState;
    *size = state_serialized_size();
    return fmi3OK;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    return to_fmi3(state_serialize(&INST->model, (const FrameworkState *)FMUState, serializedState, size));
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    return to_fmi3(state_deserialize(&INST->model, serializedState, size, (FrameworkState **)FMUState));
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity; UNSUPPORTED("fmi3GetDirectionalDerivative");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity; UNSUPPORTED("fmi3GetAdjointDerivative");
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { UNSUPPORTED("fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { UNSUPPORTED("fmi3ExitConfigurationMode"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers; UNSUPPORTED("fmi3GetIntervalDecimal");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers; UNSUPPORTED("fmi3GetIntervalFraction");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts; UNSUPPORTED("fmi3GetShiftDecimal");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; UNSUPPORTED("fmi3GetShiftFraction");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals; UNSUPPORTED("fmi3SetIntervalDecimal");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; UNSUPPORTED("fmi3SetIntervalFraction");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts; UNSUPPORTED("fmi3SetShiftDecimal");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; UNSUPPORTED("fmi3SetShiftFraction");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { (void)instance; return fmi3OK; }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    ModelInstance *m = &INST->model;
    EventUpdate ev;
    model_event_update(m, &ev);
    model_outputs(m);
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = ev.terminate ? fmi3True : fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = ev.values_changed ? fmi3True : fmi3False;
    *nextEventTimeDefined = m->has_next_event ? fmi3True : fmi3False;
    *nextEventTime = m->next_event_time;
    return fmi3OK;
}

/* ---- model exchange ---- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { (void)instance; return fmi3OK; }

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = model_step_event(&INST->model) ? fmi3True : fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) { INST->model.time = time; return fmi3OK; }

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[], size_t n) {
    if (n != N_STATES) return fail(instance, "fmi3SetContinuousStates: wrong number of states");
    model_set_states(&INST->model, continuousStates);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t n) {
    if (n != N_STATES) return fail(instance, "fmi3GetContinuousStateDerivatives: wrong number of states");
    model_derivatives(&INST->model, derivatives);
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t n) {
    if (n != N_EVENT_INDICATORS) return fail(instance, "fmi3GetEventIndicators: wrong number of indicators");
    model_event_indicators(&INST->model, eventIndicators);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t n) {
    if (n != N_STATES) return fail(instance, "fmi3GetContinuousStates: wrong number of states");
    model_get_states(&INST->model, continuousStates);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t n) {
    (void)instance;
    for (size_t i = 0; i < n; i++) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    (void)instance; *n = N_EVENT_INDICATORS; return fmi3OK;
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) { (void)instance; *n = N_STATES; return fmi3OK; }

/* ---- co-simulation ---- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) { (void)instance; return fmi3OK; }

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues; UNSUPPORTED("fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    int status = framework_do_step(&INST->model, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = INST->model.time;
    return to_fmi3(status);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime; UNSUPPORTED("fmi3ActivateModelPartition");
}
