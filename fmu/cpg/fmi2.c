/* FMI 2.0 co-simulation entry points of SpikingCPG: argument and state checks, then cpg_core.
 * Every error returns fmi2Error with a message through the importer's logger; a NULL or foreign instance
 * pointer is refused without being dereferenced beyond its magic number. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cpg_core.h"
#include "fmi2Functions.h"

#define INST_MAGIC 0x43504732u /* "CPG2" */

typedef struct {
    uint32_t magic;
    fmi2CallbackFunctions cb;
    char name[128];
    double start_time_s;
    Cpg *core;
} Inst;

static void escape_percent(const char *in, char *out, size_t n) {
    size_t k = 0;
    for (; *in && k + 2 < n; in++) {
        if (*in == '%') out[k++] = '%';
        out[k++] = *in;
    }
    out[k] = '\0';
}

static void log_cb(void *env, CpgStatus st, const char *category, const char *message) {
    Inst *x = (Inst *)env;
    char buf[2100];
    if (!x || !x->cb.logger) return;
    escape_percent(message, buf, sizeof buf); /* the logger takes a printf format */
    x->cb.logger(x->cb.componentEnvironment, x->name, (fmi2Status)st, category, buf);
}

static Inst *inst(fmi2Component c) {
    Inst *x = (Inst *)c;
    return (x && x->magic == INST_MAGIC) ? x : NULL;
}

static fmi2Status st(CpgStatus s) { return (fmi2Status)s; }

#define GET_INST(c, x)             \
    Inst *x = inst(c);             \
    if (!x) return fmi2Error

/* ------------------------------------------------------------------ common */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    GET_INST(c, x);
    if (nCategories > 0 && !categories) {
        cpg_error(x->core, "fmi2SetDebugLogging", "categories is NULL but nCategories = %zu", nCategories);
        return fmi2Error;
    }
    cpg_set_debug_logging(x->core, loggingOn ? 1 : 0);
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!functions || !functions->logger) return NULL; /* nobody to tell: the spec requires a logger */
    const char *name = instanceName ? instanceName : "";
    if (!instanceName || !*instanceName) {
        functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                          "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                          "fmi2Instantiate: SpikingCPG is a co-simulation FMU (fmuType must be fmi2CoSimulation)");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, FMU_INSTANTIATION_TOKEN) != 0) {
        functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                          "fmi2Instantiate: GUID does not match this binary's (modelDescription.xml from another build?)");
        return NULL;
    }
    Inst *x = (Inst *)calloc(1, sizeof(Inst));
    if (!x) {
        functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                          "fmi2Instantiate: out of memory");
        return NULL;
    }
    x->magic = INST_MAGIC;
    x->cb = *functions;
    snprintf(x->name, sizeof x->name, "%s", name);
    x->core = cpg_new(name, log_cb, x, loggingOn ? 1 : 0);
    if (!x->core) {
        functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                          "fmi2Instantiate: out of memory");
        free(x);
        return NULL;
    }
    return x;
}

void fmi2FreeInstance(fmi2Component c) {
    Inst *x = inst(c);
    if (!x) return;
    cpg_free(x->core);
    x->magic = 0;
    free(x);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    GET_INST(c, x);
    if (!cpg_allowed(x->core, "fmi2SetupExperiment", CPG_MASK(CPG_INSTANTIATED))) return fmi2Error;
    if (!isfinite(startTime)) {
        cpg_error(x->core, "fmi2SetupExperiment", "startTime = %g must be finite", startTime);
        return fmi2Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        cpg_error(x->core, "fmi2SetupExperiment", "stopTime = %g must be >= startTime = %g", stopTime, startTime);
        return fmi2Error;
    }
    x->start_time_s = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    GET_INST(c, x);
    return st(cpg_enter_init(x->core, x->start_time_s));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    GET_INST(c, x);
    return st(cpg_exit_init(x->core));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    GET_INST(c, x);
    return st(cpg_terminate(x->core));
}

fmi2Status fmi2Reset(fmi2Component c) {
    GET_INST(c, x);
    x->start_time_s = 0.0;
    return st(cpg_reset(x->core));
}

/* ------------------------------------------------------------------ variables */

#define CHECK_ARRAYS(F)                                                                  \
    if (nvr > 0 && (!vr || !value)) {                                                    \
        cpg_error(x->core, F, "vr or value is NULL with nvr = %zu", nvr);                \
        return fmi2Error;                                                                \
    }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    GET_INST(c, x);
    CHECK_ARRAYS("fmi2GetReal");
    for (size_t i = 0; i < nvr; i++)
        if (cpg_get_real(x->core, "fmi2GetReal", vr[i], &value[i]) != CPG_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    GET_INST(c, x);
    CHECK_ARRAYS("fmi2GetInteger");
    for (size_t i = 0; i < nvr; i++) {
        int32_t v;
        if (cpg_get_int(x->core, "fmi2GetInteger", vr[i], &v) != CPG_OK) return fmi2Error;
        value[i] = v;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    GET_INST(c, x);
    if (nvr == 0) return fmi2OK;
    cpg_error(x->core, "fmi2GetBoolean", "SpikingCPG has no Boolean variables");
    return fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    GET_INST(c, x);
    if (nvr == 0) return fmi2OK;
    cpg_error(x->core, "fmi2GetString", "SpikingCPG has no String variables");
    return fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    GET_INST(c, x);
    CHECK_ARRAYS("fmi2SetReal");
    for (size_t i = 0; i < nvr; i++)
        if (cpg_set_real(x->core, "fmi2SetReal", vr[i], value[i]) != CPG_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    GET_INST(c, x);
    CHECK_ARRAYS("fmi2SetInteger");
    for (size_t i = 0; i < nvr; i++)
        if (cpg_set_int(x->core, "fmi2SetInteger", vr[i], (int32_t)value[i]) != CPG_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    GET_INST(c, x);
    if (nvr == 0) return fmi2OK;
    cpg_error(x->core, "fmi2SetBoolean", "SpikingCPG has no Boolean variables");
    return fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    GET_INST(c, x);
    if (nvr == 0) return fmi2OK;
    cpg_error(x->core, "fmi2SetString", "SpikingCPG has no String variables");
    return fmi2Error;
}

/* ------------------------------------------------------------------ not supported (capability flags say so) */

#define UNSUPPORTED(F)                                                   \
    {                                                                    \
        GET_INST(c, x);                                                  \
        cpg_error(x->core, F, "not supported by SpikingCPG (see modelDescription.xml capabilities)"); \
        return fmi2Error;                                                \
    }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) UNSUPPORTED("fmi2GetFMUstate")
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) UNSUPPORTED("fmi2SetFMUstate")
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) UNSUPPORTED("fmi2FreeFMUstate")
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
    UNSUPPORTED("fmi2SerializedFMUstateSize")
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
    UNSUPPORTED("fmi2SerializeFMUstate")
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
    UNSUPPORTED("fmi2DeSerializeFMUstate")
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
    UNSUPPORTED("fmi2GetDirectionalDerivative")
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
    UNSUPPORTED("fmi2SetRealInputDerivatives")
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
    UNSUPPORTED("fmi2GetRealOutputDerivatives")
fmi2Status fmi2CancelStep(fmi2Component c) UNSUPPORTED("fmi2CancelStep")
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) UNSUPPORTED("fmi2GetStatus")
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) UNSUPPORTED("fmi2GetRealStatus")
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v)
    UNSUPPORTED("fmi2GetIntegerStatus")
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v)
    UNSUPPORTED("fmi2GetBooleanStatus")
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v)
    UNSUPPORTED("fmi2GetStringStatus")

/* ------------------------------------------------------------------ co-simulation step */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    GET_INST(c, x);
    return st(cpg_do_step(x->core, currentCommunicationPoint, communicationStepSize));
}
