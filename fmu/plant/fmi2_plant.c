/* FMI 2.0 co-simulation entry points of RedBotPlant over plant_core.c.
 *
 * States (FMI 2.0 CS): instantiated -> initializationMode -> stepComplete -> terminated; reset returns to
 * instantiated; any call out of this order returns fmi2Error with a message through the logger.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "plant_core.h"

typedef enum { ST_INSTANTIATED, ST_INIT, ST_STEP, ST_TERMINATED, ST_ERROR } State;
static const char *const STATE_NAMES[] = {"instantiated", "initializationMode", "stepComplete", "terminated", "error"};

typedef struct {
    PlantCore core;
    State state;
    char name[256];
    fmi2CallbackFunctions cb;
    int has_cb;
} Instance;

static void log_cb(void *env, int status, const char *category, const char *message) {
    Instance *inst = env;
    if (!inst->has_cb || inst->cb.logger == NULL) return;
    char esc[2048];
    size_t j = 0;
    for (size_t i = 0; message[i] && j + 2 < sizeof esc; i++) { /* the message is a format string for the master */
        if (message[i] == '%') esc[j++] = '%';
        esc[j++] = message[i];
    }
    esc[j] = '\0';
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, (fmi2Status)status, category, esc);
}

static int allowed(Instance *inst, const char *fn, unsigned mask) {
    if (mask & (1u << inst->state)) return 1;
    core_logf(&inst->core, CORE_ERROR, "logStatusError", "%s: not allowed in state %s", fn, STATE_NAMES[inst->state]);
    return 0;
}
#define S(x) (1u << (x))
#define CHECK(c, fn, mask) do { if ((c) == NULL) return fmi2Error; if (!allowed((Instance *)(c), fn, mask)) return fmi2Error; } while (0)

static int hexval(char ch) {
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* file:///abs/path, file:/abs/path or file://localhost/abs/path -> /abs/path (percent-decoded); 0 if not a file URI */
static int uri_to_path(const char *uri, char *out, size_t n) {
    const char *p;
    if (strncmp(uri, "file://localhost/", 17) == 0) p = uri + 16;
    else if (strncmp(uri, "file:///", 8) == 0) p = uri + 7;
    else if (strncmp(uri, "file:/", 6) == 0) p = uri + 5;
    else return 0;
    size_t j = 0;
    for (; *p && j + 1 < n; p++) {
        if (*p == '%' && hexval(p[1]) >= 0 && hexval(p[2]) >= 0) {
            out[j++] = (char)(hexval(p[1]) * 16 + hexval(p[2]));
            p += 2;
        } else {
            out[j++] = *p;
        }
    }
    out[j] = '\0';
    return 1;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[]) {
    if (c == NULL) return fmi2Error;
    ((Instance *)c)->core.debug = loggingOn != 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *inst = calloc(1, sizeof(Instance));
    if (inst == NULL) return NULL;
    snprintf(inst->name, sizeof inst->name, "%s", instanceName ? instanceName : "RedBotPlant");
    if (functions) { inst->cb = *functions; inst->has_cb = 1; }
    core_init(&inst->core, NULL, log_cb, inst);
    inst->core.debug = loggingOn != 0;
    const char *why = NULL;
    char path[4096] = "";
    if (fmuType != fmi2CoSimulation) why = "this FMU supports co-simulation only (fmuType must be fmi2CoSimulation)";
    else if (fmuGUID == NULL || strcmp(fmuGUID, FMU_INSTANTIATION_TOKEN) != 0) why = "fmuGUID does not match the binary's GUID " FMU_INSTANTIATION_TOKEN;
    else if (fmuResourceLocation && fmuResourceLocation[0] && !uri_to_path(fmuResourceLocation, path, sizeof path))
        why = "fmuResourceLocation must be a file: URI";
    if (why) {
        core_logf(&inst->core, CORE_ERROR, "logStatusError", "fmi2Instantiate: %s", why);
        free(inst);
        return NULL;
    }
    snprintf(inst->core.resource_dir, sizeof inst->core.resource_dir, "%s", path);
    inst->state = ST_INSTANTIATED;
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    if (c == NULL) return;
    core_free(&((Instance *)c)->core);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    CHECK(c, "fmi2SetupExperiment", S(ST_INSTANTIATED));
    Instance *inst = c;
    if (!(startTime == startTime) || startTime > 1e300 || startTime < -1e300)
        return (fmi2Status)(core_logf(&inst->core, CORE_ERROR, "logStatusError", "fmi2SetupExperiment: startTime = %g must be finite", startTime), CORE_ERROR);
    inst->core.start_time_s = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK(c, "fmi2EnterInitializationMode", S(ST_INSTANTIATED));
    ((Instance *)c)->state = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK(c, "fmi2ExitInitializationMode", S(ST_INIT));
    Instance *inst = c;
    if (!core_loaded(&inst->core) && core_load(&inst->core) != CORE_OK) {
        inst->state = ST_ERROR;
        return fmi2Error;
    }
    inst->state = ST_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK(c, "fmi2Terminate", S(ST_STEP) | S(ST_ERROR));
    ((Instance *)c)->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK(c, "fmi2Reset", S(ST_INSTANTIATED) | S(ST_INIT) | S(ST_STEP) | S(ST_TERMINATED) | S(ST_ERROR));
    Instance *inst = c;
    core_reset(&inst->core);
    inst->state = ST_INSTANTIATED;
    return fmi2OK;
}

/* Outputs asked for during initialization: build the model now (rebuilt if a parameter changes afterwards). */
static int ensure_outputs(Instance *inst) {
    if (inst->state == ST_INIT && !core_loaded(&inst->core)) return core_load(&inst->core) == CORE_OK;
    return 1;
}

#define GET_ALL(fn, T, getter)                                                                          \
    CHECK(c, fn, S(ST_INIT) | S(ST_STEP) | S(ST_TERMINATED) | S(ST_ERROR));                            \
    Instance *inst = c;                                                                                 \
    if (nvr && (vr == NULL || value == NULL)) return fmi2Error;                                        \
    int worst = CORE_OK;                                                                                \
    ensure_outputs(inst);                                                                               \
    for (size_t i = 0; i < nvr; i++) {                                                                  \
        T x = 0;                                                                                        \
        int st = getter(&inst->core, vr[i], &x);                                                       \
        value[i] = x;                                                                                   \
        if (st > worst) worst = st;                                                                     \
    }                                                                                                   \
    return (fmi2Status)worst;

#define SET_ALL(fn, conv, setter)                                                                       \
    CHECK(c, fn, S(ST_INSTANTIATED) | S(ST_INIT) | S(ST_STEP));                                        \
    Instance *inst = c;                                                                                 \
    if (nvr && (vr == NULL || value == NULL)) return fmi2Error;                                        \
    int can_params = inst->state == ST_INSTANTIATED || inst->state == ST_INIT;                        \
    int worst = CORE_OK;                                                                                \
    for (size_t i = 0; i < nvr; i++) {                                                                  \
        int st = setter(&inst->core, vr[i], conv(value[i]), can_params);                               \
        if (st > worst) worst = st;                                                                     \
    }                                                                                                   \
    return (fmi2Status)worst;

#define AS_IS(x) (x)
#define AS_BOOL(x) ((x) != fmi2False)

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    GET_ALL("fmi2GetReal", double, core_get_real)
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    GET_ALL("fmi2GetInteger", int, core_get_int)
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    GET_ALL("fmi2GetBoolean", int, core_get_bool)
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    CHECK(c, "fmi2GetString", S(ST_INIT) | S(ST_STEP) | S(ST_TERMINATED) | S(ST_ERROR));
    if (nvr == 0) return fmi2OK;
    core_logf(&((Instance *)c)->core, CORE_ERROR, "logStatusError", "fmi2GetString: this FMU has no String variables");
    return fmi2Error;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    SET_ALL("fmi2SetReal", AS_IS, core_set_real)
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    SET_ALL("fmi2SetInteger", AS_IS, core_set_int)
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    SET_ALL("fmi2SetBoolean", AS_BOOL, core_set_bool)
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    CHECK(c, "fmi2SetString", S(ST_INSTANTIATED) | S(ST_INIT) | S(ST_STEP));
    if (nvr == 0) return fmi2OK;
    core_logf(&((Instance *)c)->core, CORE_ERROR, "logStatusError", "fmi2SetString: this FMU has no String variables");
    return fmi2Error;
}

static fmi2Status unsupported(fmi2Component c, const char *fn) {
    if (c) core_logf(&((Instance *)c)->core, CORE_ERROR, "logStatusError", "%s: not supported by this FMU", fn);
    return fmi2Error;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return unsupported(c, "fmi2GetFMUstate"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return unsupported(c, "fmi2SetFMUstate"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return unsupported(c, "fmi2FreeFMUstate"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { return unsupported(c, "fmi2SerializedFMUstateSize"); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return unsupported(c, "fmi2SerializeFMUstate"); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { return unsupported(c, "fmi2DeSerializeFMUstate"); }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
                                        size_t nz, const fmi2Real dv[], fmi2Real df[]) {
    return unsupported(c, "fmi2GetDirectionalDerivative");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    return unsupported(c, "fmi2SetRealInputDerivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    CHECK(c, "fmi2DoStep", S(ST_STEP));
    Instance *inst = c;
    return (fmi2Status)core_do_step(&inst->core, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep (doStep is synchronous)"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    return unsupported(c, "fmi2GetStatus (doStep is synchronous)");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK(c, "fmi2GetRealStatus", S(ST_STEP) | S(ST_TERMINATED) | S(ST_ERROR));
    if (s != fmi2LastSuccessfulTime || value == NULL) return unsupported(c, "fmi2GetRealStatus (only fmi2LastSuccessfulTime)");
    return fmi2GetReal(c, (const fmi2ValueReference[]){VR_TIME}, 1, value);
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    return unsupported(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    return unsupported(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    return unsupported(c, "fmi2GetStringStatus");
}
