/* FMI 3.0 co-simulation entry points, for any model of the model interface (model.h), over the shared instance
 * (instance.c). What is particular to FMI 3 is here: logMessage, the instantiation options (no event mode, no
 * intermediate update), doStep's output arguments, the typed getters and setters of types no model has. Every
 * FMI 3.0 function is exported (importers resolve them all); those the capability flags exclude (model exchange,
 * scheduled execution, event mode, derivatives, clocks, configuration mode) return fmi3Error.
 */
#include "fmi3Functions.h"
#include "instance.h"

#define ST(x) ((fmi3Status)(x))

static void emit(const FmuInstance *x, ModelStatus status, const char *category, const char *message) {
    if (x->logger) ((fmi3LogMessageCallback)x->logger)(x->logger_env, ST(status), category, message);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    return ST(fmu_set_debug_logging(c, "fmi3SetDebugLogging", loggingOn, nCategories, categories));
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    const char *refusal = NULL;
    if (eventModeUsed) refusal = "event mode is not supported (hasEventMode = false)";
    else if (nRequiredIntermediateVariables > 0) refusal = "intermediate variable access is not supported";
    return fmu_instantiate("fmi3InstantiateCoSimulation", instanceName, instantiationToken,
                           resourcePath ? resourcePath : "", loggingOn, emit, (FmuCallback)logMessage,
                           instanceEnvironment, refusal);
}

static fmi3Instance co_simulation_only(const char *fn, fmi3InstanceEnvironment env, fmi3LogMessageCallback log) {
    if (log) log(env, fmi3Error, "logStatusError", fn);
    return NULL;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    return co_simulation_only("fmi3InstantiateModelExchange: this FMU supports co-simulation only",
                              instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    return co_simulation_only("fmi3InstantiateScheduledExecution: this FMU supports co-simulation only",
                              instanceEnvironment, logMessage);
}

void fmi3FreeInstance(fmi3Instance c) { fmu_free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    static const char *const F = "fmi3EnterInitializationMode";
    fmi3Status st = ST(fmu_setup_experiment(c, F, startTime, stopTimeDefined, stopTime));
    return st > fmi3Warning ? st : ST(fmu_enter_initialization(c, F));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    return ST(fmu_exit_initialization(c, "fmi3ExitInitializationMode"));
}
fmi3Status fmi3Terminate(fmi3Instance c) { return ST(fmu_terminate(c, "fmi3Terminate")); }
fmi3Status fmi3Reset(fmi3Instance c) { return ST(fmu_reset(c, "fmi3Reset")); }

/* ---------------------------------------------------------------- variables */

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    return ST(fmu_get(c, "fmi3GetFloat64", vr, nvr, values, nValues, FMU_FLOAT64));
}
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues) {
    return ST(fmu_get(c, "fmi3GetInt32", vr, nvr, values, nValues, FMU_INT32));
}
fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues) {
    return ST(fmu_get(c, "fmi3GetBoolean", vr, nvr, values, nValues, FMU_BOOLEAN));
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues) {
    return ST(fmu_set(c, "fmi3SetFloat64", vr, nvr, values, nValues, FMU_FLOAT64));
}
fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues) {
    return ST(fmu_set(c, "fmi3SetInt32", vr, nvr, values, nValues, FMU_INT32));
}
fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean values[],
                          size_t nValues) {
    return ST(fmu_set(c, "fmi3SetBoolean", vr, nvr, values, nValues, FMU_BOOLEAN));
}

/* Types no model has variables of: an empty request is fine, anything else is an error. */
#define NO_VARIABLES(Name, T)                                                                                   \
    fmi3Status fmi3Get##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, T values[],             \
                             size_t nValues) {                                                                  \
        return ST(fmu_no_variables(c, "fmi3Get" #Name, nvr, #Name));                                           \
    }                                                                                                           \
    fmi3Status fmi3Set##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const T values[],       \
                             size_t nValues) {                                                                  \
        return ST(fmu_no_variables(c, "fmi3Set" #Name, nvr, #Name));                                           \
    }
NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)
NO_VARIABLES(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    return ST(fmu_no_variables(c, "fmi3GetBinary", nvr, "Binary"));
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    return ST(fmu_no_variables(c, "fmi3SetBinary", nvr, "Binary"));
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    return ST(fmu_no_variables(c, "fmi3GetClock", nvr, "Clock"));
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    return ST(fmu_no_variables(c, "fmi3SetClock", nvr, "Clock"));
}

/* ---------------------------------------------------------------- co-simulation */

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    static const char *const F = "fmi3DoStep";
    FmuInstance *x = fmu_instance(c);
    if (x == NULL) return fmi3Error;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return ST(fmu_error(x, F, "an output argument pointer is NULL"));
    ModelStatus st = fmu_do_step(x, F, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = model_time(x->model);
    return ST(st);
}

/* Model exchange only: this FMU has no event indicators and no continuous states. */
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    if (fmu_instance(c) == NULL || n == NULL) return fmi3Error;
    *n = 0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    if (fmu_instance(c) == NULL || n == NULL) return fmi3Error;
    *n = 0;
    return fmi3OK;
}

/* ---------------------------------------------------------------- FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    return ST(fmu_get_state(c, "fmi3GetFMUState", state));
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    return ST(fmu_set_state(c, "fmi3SetFMUState", state));
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    return ST(fmu_free_state(c, "fmi3FreeFMUState", state));
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size) {
    return ST(fmu_serialized_state_size(c, "fmi3SerializedFMUStateSize", state, size));
}
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[], size_t size) {
    return ST(fmu_serialize_state(c, "fmi3SerializeFMUState", state, bytes, size));
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size, fmi3FMUState *state) {
    return ST(fmu_deserialize_state(c, "fmi3DeserializeFMUState", bytes, size, state));
}

/* ---------------------------------------------------------------- excluded by the capability flags */

#define UNSUPPORTED(name) { return ST(fmu_unsupported(c, name)); }

fmi3Status fmi3EnterEventMode(fmi3Instance c) UNSUPPORTED("fmi3EnterEventMode")
fmi3Status fmi3EnterStepMode(fmi3Instance c) UNSUPPORTED("fmi3EnterStepMode (no event mode)")
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n)
    UNSUPPORTED("fmi3GetNumberOfVariableDependencies")
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies)
    UNSUPPORTED("fmi3GetVariableDependencies")
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
    UNSUPPORTED("fmi3GetDirectionalDerivative")
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
    UNSUPPORTED("fmi3GetAdjointDerivative")
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) UNSUPPORTED("fmi3EnterConfigurationMode")
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) UNSUPPORTED("fmi3ExitConfigurationMode")
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) UNSUPPORTED("fmi3GetIntervalDecimal")
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
    UNSUPPORTED("fmi3GetIntervalFraction")
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[])
    UNSUPPORTED("fmi3GetShiftDecimal")
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) UNSUPPORTED("fmi3GetShiftFraction")
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) UNSUPPORTED("fmi3SetIntervalDecimal")
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
    UNSUPPORTED("fmi3SetIntervalFraction")
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 shifts[])
    UNSUPPORTED("fmi3SetShiftDecimal")
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
    UNSUPPORTED("fmi3SetShiftFraction")
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) UNSUPPORTED("fmi3EvaluateDiscreteStates")
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) UNSUPPORTED("fmi3UpdateDiscreteStates")
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) UNSUPPORTED("fmi3EnterContinuousTimeMode")
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
    UNSUPPORTED("fmi3CompletedIntegratorStep")
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) UNSUPPORTED("fmi3SetTime")
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx)
    UNSUPPORTED("fmi3SetContinuousStates")
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx)
    UNSUPPORTED("fmi3GetContinuousStateDerivatives")
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz) UNSUPPORTED("fmi3GetEventIndicators")
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) UNSUPPORTED("fmi3GetContinuousStates")
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx)
    UNSUPPORTED("fmi3GetNominalsOfContinuousStates")
fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) UNSUPPORTED("fmi3GetOutputDerivatives")
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference, fmi3Float64 activationTime)
    UNSUPPORTED("fmi3ActivateModelPartition")
