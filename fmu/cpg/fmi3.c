/* FMI 3.0 co-simulation entry points of SpikingCPG: argument and state checks, then cpg_core.
 * Every FMI 3.0 function is exported (importers resolve them all); those the capability flags exclude
 * (event mode, FMU state, derivatives, clocks, model exchange, scheduled execution) return fmi3Error with
 * a logged reason. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cpg_core.h"
#include "fmi3Functions.h"

#define INST_MAGIC 0x43504733u /* "CPG3" */

typedef struct {
    uint32_t magic;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    Cpg *core;
} Inst;

static void log_cb(void *env, CpgStatus st, const char *category, const char *message) {
    Inst *x = (Inst *)env;
    if (x && x->log) x->log(x->env, (fmi3Status)st, category, message);
}

static Inst *inst(fmi3Instance c) {
    Inst *x = (Inst *)c;
    return (x && x->magic == INST_MAGIC) ? x : NULL;
}

static fmi3Status st(CpgStatus s) { return (fmi3Status)s; }

#define GET_INST(c, x)             \
    Inst *x = inst(c);             \
    if (!x) return fmi3Error

/* ------------------------------------------------------------------ common */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    GET_INST(c, x);
    if (nCategories > 0 && !categories) {
        cpg_error(x->core, "fmi3SetDebugLogging", "categories is NULL but nCategories = %zu", nCategories);
        return fmi3Error;
    }
    cpg_set_debug_logging(x->core, loggingOn ? 1 : 0);
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
#define FAIL(msg)                                                                         \
    do {                                                                                  \
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", msg); \
        return NULL;                                                                      \
    } while (0)
    if (!instanceName || !*instanceName) FAIL("fmi3InstantiateCoSimulation: instanceName must be a non-empty string");
    if (!instantiationToken || strcmp(instantiationToken, FMU_INSTANTIATION_TOKEN) != 0)
        FAIL("fmi3InstantiateCoSimulation: instantiationToken does not match this binary's "
             "(modelDescription.xml from another build?)");
    if (eventModeUsed) FAIL("fmi3InstantiateCoSimulation: SpikingCPG has no event mode (hasEventMode=false)");
    if (nRequiredIntermediateVariables > 0)
        FAIL("fmi3InstantiateCoSimulation: SpikingCPG provides no intermediate updates");
    Inst *x = (Inst *)calloc(1, sizeof(Inst));
    if (!x) FAIL("fmi3InstantiateCoSimulation: out of memory");
    x->magic = INST_MAGIC;
    x->env = instanceEnvironment;
    x->log = logMessage;
    x->core = cpg_new(instanceName, log_cb, x, loggingOn ? 1 : 0);
    if (!x->core) {
        free(x);
        FAIL("fmi3InstantiateCoSimulation: out of memory");
    }
    return x;
#undef FAIL
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: SpikingCPG is a co-simulation FMU only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: SpikingCPG is a co-simulation FMU only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) {
    Inst *x = inst(c);
    if (!x) return;
    cpg_free(x->core);
    x->magic = 0;
    free(x);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    GET_INST(c, x);
    if (stopTimeDefined && !(stopTime >= startTime)) {
        cpg_error(x->core, "fmi3EnterInitializationMode", "stopTime = %g must be >= startTime = %g", stopTime,
                  startTime);
        return fmi3Error;
    }
    return st(cpg_enter_init(x->core, startTime));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    GET_INST(c, x);
    return st(cpg_exit_init(x->core));
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    GET_INST(c, x);
    return st(cpg_terminate(x->core));
}

fmi3Status fmi3Reset(fmi3Instance c) {
    GET_INST(c, x);
    return st(cpg_reset(x->core));
}

/* ------------------------------------------------------------------ variables */

#define CHECK_ARRAYS(F)                                                                                       \
    if (nvr > 0 && (!vr || !values)) {                                                                        \
        cpg_error(x->core, F, "valueReferences or values is NULL with nValueReferences = %zu", nvr);          \
        return fmi3Error;                                                                                     \
    }                                                                                                         \
    if (nValues != nvr) {                                                                                     \
        cpg_error(x->core, F, "nValues = %zu must equal nValueReferences = %zu (all variables are scalars)",  \
                  nValues, nvr);                                                                              \
        return fmi3Error;                                                                                     \
    }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    GET_INST(c, x);
    CHECK_ARRAYS("fmi3GetFloat64");
    for (size_t i = 0; i < nvr; i++)
        if (cpg_get_real(x->core, "fmi3GetFloat64", vr[i], &values[i]) != CPG_OK) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues) {
    GET_INST(c, x);
    CHECK_ARRAYS("fmi3SetFloat64");
    for (size_t i = 0; i < nvr; i++)
        if (cpg_set_real(x->core, "fmi3SetFloat64", vr[i], values[i]) != CPG_OK) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues) {
    GET_INST(c, x);
    CHECK_ARRAYS("fmi3GetInt32");
    for (size_t i = 0; i < nvr; i++)
        if (cpg_get_int(x->core, "fmi3GetInt32", vr[i], &values[i]) != CPG_OK) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues) {
    GET_INST(c, x);
    CHECK_ARRAYS("fmi3SetInt32");
    for (size_t i = 0; i < nvr; i++)
        if (cpg_set_int(x->core, "fmi3SetInt32", vr[i], values[i]) != CPG_OK) return fmi3Error;
    return fmi3OK;
}

/* Types SpikingCPG has no variables of: an empty request is fine, anything else is an error. */
#define NO_SUCH_TYPE(F, T, CONST)                                                                         \
    fmi3Status F(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, CONST T values[], size_t nValues) { \
        GET_INST(c, x);                                                                                   \
        if (nvr == 0) return fmi3OK;                                                                      \
        cpg_error(x->core, #F, "SpikingCPG has no " #T " variables (value reference %u)", (unsigned)vr[0]); \
        return fmi3Error;                                                                                 \
    }
#define EMPTY
NO_SUCH_TYPE(fmi3GetFloat32, fmi3Float32, EMPTY)
NO_SUCH_TYPE(fmi3GetInt8, fmi3Int8, EMPTY)
NO_SUCH_TYPE(fmi3GetUInt8, fmi3UInt8, EMPTY)
NO_SUCH_TYPE(fmi3GetInt16, fmi3Int16, EMPTY)
NO_SUCH_TYPE(fmi3GetUInt16, fmi3UInt16, EMPTY)
NO_SUCH_TYPE(fmi3GetUInt32, fmi3UInt32, EMPTY)
NO_SUCH_TYPE(fmi3GetInt64, fmi3Int64, EMPTY)
NO_SUCH_TYPE(fmi3GetUInt64, fmi3UInt64, EMPTY)
NO_SUCH_TYPE(fmi3GetBoolean, fmi3Boolean, EMPTY)
NO_SUCH_TYPE(fmi3GetString, fmi3String, EMPTY)
NO_SUCH_TYPE(fmi3SetFloat32, fmi3Float32, const)
NO_SUCH_TYPE(fmi3SetInt8, fmi3Int8, const)
NO_SUCH_TYPE(fmi3SetUInt8, fmi3UInt8, const)
NO_SUCH_TYPE(fmi3SetInt16, fmi3Int16, const)
NO_SUCH_TYPE(fmi3SetUInt16, fmi3UInt16, const)
NO_SUCH_TYPE(fmi3SetUInt32, fmi3UInt32, const)
NO_SUCH_TYPE(fmi3SetInt64, fmi3Int64, const)
NO_SUCH_TYPE(fmi3SetUInt64, fmi3UInt64, const)
NO_SUCH_TYPE(fmi3SetBoolean, fmi3Boolean, const)
NO_SUCH_TYPE(fmi3SetString, fmi3String, const)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    GET_INST(c, x);
    if (nvr == 0) return fmi3OK;
    cpg_error(x->core, "fmi3GetBinary", "SpikingCPG has no Binary variables");
    return fmi3Error;
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    GET_INST(c, x);
    if (nvr == 0) return fmi3OK;
    cpg_error(x->core, "fmi3SetBinary", "SpikingCPG has no Binary variables");
    return fmi3Error;
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    GET_INST(c, x);
    if (nvr == 0) return fmi3OK;
    cpg_error(x->core, "fmi3GetClock", "SpikingCPG has no Clock variables");
    return fmi3Error;
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    GET_INST(c, x);
    if (nvr == 0) return fmi3OK;
    cpg_error(x->core, "fmi3SetClock", "SpikingCPG has no Clock variables");
    return fmi3Error;
}

/* ------------------------------------------------------------------ not supported (capability flags say so) */

#define UNSUPPORTED(F)                                                                            \
    {                                                                                             \
        GET_INST(c, x);                                                                           \
        cpg_error(x->core, F, "not supported by SpikingCPG (see modelDescription.xml capabilities)"); \
        return fmi3Error;                                                                         \
    }

fmi3Status fmi3EnterEventMode(fmi3Instance c) UNSUPPORTED("fmi3EnterEventMode")
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference v, size_t *n)
    UNSUPPORTED("fmi3GetNumberOfVariableDependencies")
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent, size_t a[],
                                       fmi3ValueReference b[], size_t d[], fmi3DependencyKind k[], size_t n)
    UNSUPPORTED("fmi3GetVariableDependencies")
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *s) UNSUPPORTED("fmi3GetFMUState")
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState s) UNSUPPORTED("fmi3SetFMUState")
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *s) UNSUPPORTED("fmi3FreeFMUState")
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState s, size_t *n)
    UNSUPPORTED("fmi3SerializedFMUStateSize")
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState s, fmi3Byte b[], size_t n)
    UNSUPPORTED("fmi3SerializeFMUState")
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte b[], size_t n, fmi3FMUState *s)
    UNSUPPORTED("fmi3DeserializeFMUState")
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                        const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[],
                                        size_t ns, fmi3Float64 sens[], size_t nsens)
    UNSUPPORTED("fmi3GetDirectionalDerivative")
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                    const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
                                    fmi3Float64 sens[], size_t nsens) UNSUPPORTED("fmi3GetAdjointDerivative")
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) UNSUPPORTED("fmi3EnterConfigurationMode")
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) UNSUPPORTED("fmi3ExitConfigurationMode")
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference v[], size_t n, fmi3Float64 iv[],
                                  fmi3IntervalQualifier q[]) UNSUPPORTED("fmi3GetIntervalDecimal")
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference v[], size_t n, fmi3UInt64 cnt[],
                                   fmi3UInt64 res[], fmi3IntervalQualifier q[]) UNSUPPORTED("fmi3GetIntervalFraction")
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference v[], size_t n, fmi3Float64 sh[])
    UNSUPPORTED("fmi3GetShiftDecimal")
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference v[], size_t n, fmi3UInt64 cnt[],
                                fmi3UInt64 res[]) UNSUPPORTED("fmi3GetShiftFraction")
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference v[], size_t n, const fmi3Float64 iv[])
    UNSUPPORTED("fmi3SetIntervalDecimal")
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference v[], size_t n, const fmi3UInt64 cnt[],
                                   const fmi3UInt64 res[]) UNSUPPORTED("fmi3SetIntervalFraction")
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference v[], size_t n, const fmi3Float64 sh[])
    UNSUPPORTED("fmi3SetShiftDecimal")
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference v[], size_t n, const fmi3UInt64 cnt[],
                                const fmi3UInt64 res[]) UNSUPPORTED("fmi3SetShiftFraction")
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) UNSUPPORTED("fmi3EvaluateDiscreteStates")
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *a, fmi3Boolean *b, fmi3Boolean *d, fmi3Boolean *e,
                                    fmi3Boolean *f, fmi3Float64 *t) UNSUPPORTED("fmi3UpdateDiscreteStates")
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) UNSUPPORTED("fmi3EnterContinuousTimeMode")
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean n, fmi3Boolean *e, fmi3Boolean *t)
    UNSUPPORTED("fmi3CompletedIntegratorStep")
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) UNSUPPORTED("fmi3SetTime")
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 s[], size_t n)
    UNSUPPORTED("fmi3SetContinuousStates")
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 d[], size_t n)
    UNSUPPORTED("fmi3GetContinuousStateDerivatives")
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 e[], size_t n) UNSUPPORTED("fmi3GetEventIndicators")
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 s[], size_t n) UNSUPPORTED("fmi3GetContinuousStates")
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 s[], size_t n)
    UNSUPPORTED("fmi3GetNominalsOfContinuousStates")
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) UNSUPPORTED("fmi3GetNumberOfEventIndicators")
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) UNSUPPORTED("fmi3GetNumberOfContinuousStates")
fmi3Status fmi3EnterStepMode(fmi3Instance c) UNSUPPORTED("fmi3EnterStepMode")
fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference v[], size_t n, const fmi3Int32 o[],
                                    fmi3Float64 val[], size_t nv) UNSUPPORTED("fmi3GetOutputDerivatives")
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clk, fmi3Float64 t)
    UNSUPPORTED("fmi3ActivateModelPartition")

/* ------------------------------------------------------------------ co-simulation step */

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    GET_INST(c, x);
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        cpg_error(x->core, "fmi3DoStep", "an output argument pointer is NULL");
        return fmi3Error;
    }
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    CpgStatus s = cpg_do_step(x->core, currentCommunicationPoint, communicationStepSize);
    *lastSuccessfulTime = cpg_time_s(x->core);
    return st(s);
}
