/* FMI 2.0 co-simulation entry points, for any model of the model interface (model.h), over the shared instance
 * (instance.c). What is particular to FMI 2 is here: the callback struct and its printf-style logger, the
 * resource location as a file: URI, setupExperiment, the status getters, the FMU state. Every function of the FMI 2.0
 * standard is exported (strict importers resolve them all); those of model exchange, and the others the capability
 * flags exclude, return fmi2Error with a logged reason.
 */
#include "fmi2Functions.h"
#include "instance.h"

#define ST(x) ((fmi2Status)(x))

/* The logger takes a printf format: a literal '%' in the message is doubled. */
static void emit(const FmuInstance *x, ModelStatus status, const char *category, const char *message) {
    char escaped[2100];
    size_t k = 0;
    for (; *message && k + 2 < sizeof escaped; message++) {
        if (*message == '%') escaped[k++] = '%';
        escaped[k++] = *message;
    }
    escaped[k] = '\0';
    ((fmi2CallbackLogger)x->logger)(x->logger_env, x->name, ST(status), category, escaped);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    return ST(fmu_set_debug_logging(c, "fmi2SetDebugLogging", loggingOn != fmi2False, nCategories, categories));
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (functions == NULL || functions->logger == NULL) return NULL; /* nobody to tell: FMI 2 requires a logger */
    char path[4096] = "";
    const char *resource_dir = path;
    if (fmuResourceLocation && fmuResourceLocation[0] &&
        !fmu_file_uri_to_path(fmuResourceLocation, path, sizeof path))
        resource_dir = NULL;
    const char *refusal = fmuType == fmi2CoSimulation
                              ? NULL
                              : "this FMU supports co-simulation only (fmuType must be fmi2CoSimulation)";
    return fmu_instantiate("fmi2Instantiate", instanceName, fmuGUID, resource_dir, loggingOn != fmi2False, emit,
                           (FmuCallback)functions->logger, functions->componentEnvironment, refusal);
}

void fmi2FreeInstance(fmi2Component c) { fmu_free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    return ST(fmu_setup_experiment(c, "fmi2SetupExperiment", startTime, stopTimeDefined != fmi2False, stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return ST(fmu_enter_initialization(c, "fmi2EnterInitializationMode"));
}
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return ST(fmu_exit_initialization(c, "fmi2ExitInitializationMode"));
}
fmi2Status fmi2Terminate(fmi2Component c) { return ST(fmu_terminate(c, "fmi2Terminate")); }
fmi2Status fmi2Reset(fmi2Component c) { return ST(fmu_reset(c, "fmi2Reset")); }

/* ---------------------------------------------------------------- variables */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return ST(fmu_get(c, "fmi2GetReal", vr, nvr, value, nvr, FMU_FLOAT64));
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return ST(fmu_get(c, "fmi2GetInteger", vr, nvr, value, nvr, FMU_INT32));
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    return ST(fmu_get(c, "fmi2GetBoolean", vr, nvr, value, nvr, FMU_BOOLEAN_INT));
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    return ST(fmu_no_variables(c, "fmi2GetString", nvr, "String"));
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return ST(fmu_set(c, "fmi2SetReal", vr, nvr, value, nvr, FMU_FLOAT64));
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return ST(fmu_set(c, "fmi2SetInteger", vr, nvr, value, nvr, FMU_INT32));
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    return ST(fmu_set(c, "fmi2SetBoolean", vr, nvr, value, nvr, FMU_BOOLEAN_INT));
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    return ST(fmu_no_variables(c, "fmi2SetString", nvr, "String"));
}

/* ---------------------------------------------------------------- co-simulation */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    return ST(fmu_do_step(c, "fmi2DoStep", currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (s != fmi2LastSuccessfulTime) return ST(fmu_unsupported(c, "fmi2GetRealStatus (only fmi2LastSuccessfulTime)"));
    return ST(fmu_last_successful_time(c, "fmi2GetRealStatus", value));
}

/* ---------------------------------------------------------------- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    return ST(fmu_get_state(c, "fmi2GetFMUstate", state));
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    return ST(fmu_set_state(c, "fmi2SetFMUstate", state));
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    return ST(fmu_free_state(c, "fmi2FreeFMUstate", state));
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    return ST(fmu_serialized_state_size(c, "fmi2SerializedFMUstateSize", state, size));
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    return ST(fmu_serialize_state(c, "fmi2SerializeFMUstate", state, (unsigned char *)bytes, size));
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    return ST(fmu_deserialize_state(c, "fmi2DeSerializeFMUstate", (const unsigned char *)bytes, size, state));
}

/* ---------------------------------------------------------------- excluded by the capability flags */

#define UNSUPPORTED(name) { return ST(fmu_unsupported(c, name)); }

fmi2Status fmi2CancelStep(fmi2Component c) UNSUPPORTED("fmi2CancelStep (doStep is synchronous)")
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
    UNSUPPORTED("fmi2GetStatus (doStep is synchronous)")
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
    UNSUPPORTED("fmi2GetIntegerStatus")
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
    UNSUPPORTED("fmi2GetBooleanStatus")
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
    UNSUPPORTED("fmi2GetStringStatus")
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknowns[], size_t nUnknown,
                                        const fmi2ValueReference knowns[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) UNSUPPORTED("fmi2GetDirectionalDerivative")
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
    UNSUPPORTED("fmi2SetRealInputDerivatives")
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
    UNSUPPORTED("fmi2GetRealOutputDerivatives")

/* Model exchange (fmuType fmi2ModelExchange is refused at instantiation) */
#define ME_ONLY(name) UNSUPPORTED(name " (model exchange; this FMU is co-simulation only)")

fmi2Status fmi2EnterEventMode(fmi2Component c) ME_ONLY("fmi2EnterEventMode")
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) ME_ONLY("fmi2NewDiscreteStates")
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) ME_ONLY("fmi2EnterContinuousTimeMode")
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
    ME_ONLY("fmi2CompletedIntegratorStep")
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) ME_ONLY("fmi2SetTime")
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) ME_ONLY("fmi2SetContinuousStates")
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) ME_ONLY("fmi2GetDerivatives")
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
    ME_ONLY("fmi2GetEventIndicators")
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) ME_ONLY("fmi2GetContinuousStates")
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
    ME_ONLY("fmi2GetNominalsOfContinuousStates")
