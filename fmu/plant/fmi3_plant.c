/* FMI 3.0 co-simulation entry points of RedBotPlant over plant_core.c (the same core as fmi2_plant.c).
 *
 * States (FMI 3.0 CS without event mode): instantiated -> initializationMode -> stepMode -> terminated; reset
 * returns to instantiated; any call out of this order returns fmi3Error with a message through logMessage.
 * Only Float64, Int32 and Boolean variables exist; the other typed getters/setters and the optional capabilities
 * (FMU state, derivatives, clocks, configuration mode, model exchange, scheduled execution) return fmi3Error.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "plant_core.h"

typedef enum { ST_INSTANTIATED, ST_INIT, ST_STEP, ST_TERMINATED, ST_ERROR } State;
static const char *const STATE_NAMES[] = {"instantiated", "initializationMode", "stepMode", "terminated", "error"};

typedef struct {
    PlantCore core;
    State state;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log_message;
} Instance;

static void log_cb(void *env, int status, const char *category, const char *message) {
    Instance *inst = env;
    if (inst->log_message) inst->log_message(inst->env, (fmi3Status)status, category, message);
}

static int allowed(Instance *inst, const char *fn, unsigned mask) {
    if (mask & (1u << inst->state)) return 1;
    core_logf(&inst->core, CORE_ERROR, "logStatusError", "%s: not allowed in state %s", fn, STATE_NAMES[inst->state]);
    return 0;
}
#define S(x) (1u << (x))
#define CHECK(c, fn, mask) do { if ((c) == NULL) return fmi3Error; if (!allowed((Instance *)(c), fn, mask)) return fmi3Error; } while (0)

static fmi3Status unsupported(fmi3Instance c, const char *fn) {
    if (c) core_logf(&((Instance *)c)->core, CORE_ERROR, "logStatusError", "%s: not supported by this FMU", fn);
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories, const fmi3String categories[]) {
    if (c == NULL) return fmi3Error;
    ((Instance *)c)->core.debug = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                          fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                               fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                         fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    Instance *inst = calloc(1, sizeof(Instance));
    if (inst == NULL) return NULL;
    inst->env = instanceEnvironment;
    inst->log_message = logMessage;
    core_init(&inst->core, resourcePath, log_cb, inst);
    inst->core.debug = loggingOn;
    const char *why = NULL;
    if (instantiationToken == NULL || strcmp(instantiationToken, FMU_INSTANTIATION_TOKEN) != 0)
        why = "instantiationToken does not match the binary's token " FMU_INSTANTIATION_TOKEN;
    else if (eventModeUsed) why = "event mode is not supported (hasEventMode = false)";
    else if (nRequiredIntermediateVariables) why = "intermediate variable access is not supported";
    if (why) {
        core_logf(&inst->core, CORE_ERROR, "logStatusError", "fmi3InstantiateCoSimulation: %s", why);
        free(inst);
        return NULL;
    }
    inst->state = ST_INSTANTIATED;
    return inst;
}

void fmi3FreeInstance(fmi3Instance c) {
    if (c == NULL) return;
    core_free(&((Instance *)c)->core);
    free(c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    CHECK(c, "fmi3EnterInitializationMode", S(ST_INSTANTIATED));
    Instance *inst = c;
    if (!(startTime == startTime) || startTime > 1e300 || startTime < -1e300) {
        core_logf(&inst->core, CORE_ERROR, "logStatusError", "fmi3EnterInitializationMode: startTime = %g must be finite", startTime);
        return fmi3Error;
    }
    inst->core.start_time_s = startTime;
    inst->state = ST_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    CHECK(c, "fmi3ExitInitializationMode", S(ST_INIT));
    Instance *inst = c;
    if (!core_loaded(&inst->core) && core_load(&inst->core) != CORE_OK) {
        inst->state = ST_ERROR;
        return fmi3Error;
    }
    inst->state = ST_STEP;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) { return unsupported(c, "fmi3EnterEventMode"); }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { return unsupported(c, "fmi3EnterStepMode (no event mode)"); }

fmi3Status fmi3Terminate(fmi3Instance c) {
    CHECK(c, "fmi3Terminate", S(ST_STEP) | S(ST_ERROR));
    ((Instance *)c)->state = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    CHECK(c, "fmi3Reset", S(ST_INSTANTIATED) | S(ST_INIT) | S(ST_STEP) | S(ST_TERMINATED) | S(ST_ERROR));
    Instance *inst = c;
    core_reset(&inst->core);
    inst->state = ST_INSTANTIATED;
    return fmi3OK;
}

static int ensure_outputs(Instance *inst) {
    if (inst->state == ST_INIT && !core_loaded(&inst->core)) return core_load(&inst->core) == CORE_OK;
    return 1;
}

static int counts_ok(Instance *inst, const char *fn, const void *vr, size_t nvr, const void *values, size_t nValues) {
    if (nvr && (vr == NULL || values == NULL)) {
        core_logf(&inst->core, CORE_ERROR, "logStatusError", "%s: NULL value references or values", fn);
        return 0;
    }
    if (nValues != nvr) {
        core_logf(&inst->core, CORE_ERROR, "logStatusError", "%s: nValues = %zu but nValueReferences = %zu (all variables are scalars)",
                  fn, nValues, nvr);
        return 0;
    }
    return 1;
}

#define GET_ALL(fn, T, getter)                                                                          \
    CHECK(c, fn, S(ST_INIT) | S(ST_STEP) | S(ST_TERMINATED) | S(ST_ERROR));                            \
    Instance *inst = c;                                                                                 \
    if (!counts_ok(inst, fn, vr, nvr, values, nValues)) return fmi3Error;                              \
    int worst = CORE_OK;                                                                                \
    ensure_outputs(inst);                                                                               \
    for (size_t i = 0; i < nvr; i++) {                                                                  \
        T x = 0;                                                                                        \
        int st = getter(&inst->core, vr[i], &x);                                                       \
        values[i] = x;                                                                                  \
        if (st > worst) worst = st;                                                                     \
    }                                                                                                   \
    return (fmi3Status)worst;

#define SET_ALL(fn, conv, setter)                                                                       \
    CHECK(c, fn, S(ST_INSTANTIATED) | S(ST_INIT) | S(ST_STEP));                                        \
    Instance *inst = c;                                                                                 \
    if (!counts_ok(inst, fn, vr, nvr, values, nValues)) return fmi3Error;                              \
    int can_params = inst->state == ST_INSTANTIATED || inst->state == ST_INIT;                        \
    int worst = CORE_OK;                                                                                \
    for (size_t i = 0; i < nvr; i++) {                                                                  \
        int st = setter(&inst->core, vr[i], conv(values[i]), can_params);                              \
        if (st > worst) worst = st;                                                                     \
    }                                                                                                   \
    return (fmi3Status)worst;

#define AS_IS(x) (x)
#define AS_INT(x) ((int)(x))

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[], size_t nValues) {
    GET_ALL("fmi3GetFloat64", double, core_get_real)
}
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[], size_t nValues) {
    GET_ALL("fmi3GetInt32", int, core_get_int)
}
fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[], size_t nValues) {
    GET_ALL("fmi3GetBoolean", int, core_get_bool)
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[], size_t nValues) {
    SET_ALL("fmi3SetFloat64", AS_IS, core_set_real)
}
fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[], size_t nValues) {
    SET_ALL("fmi3SetInt32", AS_IS, core_set_int)
}
fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean values[], size_t nValues) {
    SET_ALL("fmi3SetBoolean", AS_INT, core_set_bool)
}

/* Types this FMU has no variables of: nothing to get or set. */
#define NO_TYPE(Name, T)                                                                                              \
    fmi3Status fmi3Get##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, T values[], size_t nValues) { \
        return nvr == 0 ? fmi3OK : unsupported(c, "fmi3Get" #Name " (no " #Name " variables)");                     \
    }                                                                                                                 \
    fmi3Status fmi3Set##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const T values[], size_t nValues) { \
        return nvr == 0 ? fmi3OK : unsupported(c, "fmi3Set" #Name " (no " #Name " variables)");                     \
    }
NO_TYPE(Float32, fmi3Float32)
NO_TYPE(Int8, fmi3Int8)
NO_TYPE(UInt8, fmi3UInt8)
NO_TYPE(Int16, fmi3Int16)
NO_TYPE(UInt16, fmi3UInt16)
NO_TYPE(UInt32, fmi3UInt32)
NO_TYPE(Int64, fmi3Int64)
NO_TYPE(UInt64, fmi3UInt64)
NO_TYPE(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    return nvr == 0 ? fmi3OK : unsupported(c, "fmi3GetBinary (no Binary variables)");
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    return nvr == 0 ? fmi3OK : unsupported(c, "fmi3SetBinary (no Binary variables)");
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    return nvr == 0 ? fmi3OK : unsupported(c, "fmi3GetClock (no clocks)");
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    return nvr == 0 ? fmi3OK : unsupported(c, "fmi3SetClock (no clocks)");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n) {
    return unsupported(c, "fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    return unsupported(c, "fmi3GetVariableDependencies");
}
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *s) { return unsupported(c, "fmi3GetFMUState"); }
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState s) { return unsupported(c, "fmi3SetFMUState"); }
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *s) { return unsupported(c, "fmi3FreeFMUState"); }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState s, size_t *size) { return unsupported(c, "fmi3SerializedFMUStateSize"); }
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState s, fmi3Byte b[], size_t size) { return unsupported(c, "fmi3SerializeFMUState"); }
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte b[], size_t size, fmi3FMUState *s) { return unsupported(c, "fmi3DeserializeFMUState"); }
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    return unsupported(c, "fmi3GetDirectionalDerivative");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    return unsupported(c, "fmi3GetAdjointDerivative");
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { return unsupported(c, "fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { return unsupported(c, "fmi3ExitConfigurationMode"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    return unsupported(c, "fmi3GetIntervalDecimal");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    return unsupported(c, "fmi3GetIntervalFraction");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    return unsupported(c, "fmi3GetShiftDecimal");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    return unsupported(c, "fmi3GetShiftFraction");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 intervals[]) {
    return unsupported(c, "fmi3SetIntervalDecimal");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    return unsupported(c, "fmi3SetIntervalFraction");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 shifts[]) {
    return unsupported(c, "fmi3SetShiftDecimal");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    return unsupported(c, "fmi3SetShiftFraction");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { return unsupported(c, "fmi3EvaluateDiscreteStates"); }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate, fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged, fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime) {
    return unsupported(c, "fmi3UpdateDiscreteStates");
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { return unsupported(c, "fmi3EnterContinuousTimeMode"); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    return unsupported(c, "fmi3CompletedIntegratorStep");
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) { return unsupported(c, "fmi3SetTime"); }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) { return unsupported(c, "fmi3SetContinuousStates"); }
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx) {
    return unsupported(c, "fmi3GetContinuousStateDerivatives");
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz) { return unsupported(c, "fmi3GetEventIndicators"); }
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) { return unsupported(c, "fmi3GetContinuousStates"); }
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx) {
    return unsupported(c, "fmi3GetNominalsOfContinuousStates");
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    if (c == NULL || n == NULL) return fmi3Error;
    *n = 0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    if (c == NULL || n == NULL) return fmi3Error;
    *n = 0;
    return fmi3OK;
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    return unsupported(c, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    CHECK(c, "fmi3DoStep", S(ST_STEP));
    Instance *inst = c;
    int st = core_do_step(&inst->core, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = false;
    if (terminateSimulation) *terminateSimulation = false;
    if (earlyReturn) *earlyReturn = false;
    if (lastSuccessfulTime) core_get_real(&inst->core, VR_TIME, lastSuccessfulTime);
    return (fmi3Status)st;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference, fmi3Float64 activationTime) {
    return unsupported(c, "fmi3ActivateModelPartition");
}
