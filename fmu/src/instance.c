/* The FMU instance both FMI layers share: see instance.h. */
#include "instance.h"

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define INSTANCE_MAGIC 0x464d5549u /* "FMUI" */

#if FMU_FMI_VERSION == 2
#define STEP_PHASE_NAME "stepComplete"
#define TOKEN_NAME "fmuGUID"
#else
#define STEP_PHASE_NAME "stepMode"
#define TOKEN_NAME "instantiationToken"
#endif
static const char *const PHASE_NAME[] = {"instantiated", "initializationMode", STEP_PHASE_NAME, "terminated"};

/* ---------------------------------------------------------------- logging */

static void deliver(const FmuInstance *x, ModelStatus status, const char *category, const char *message) {
    if (x->emit && (status != MODEL_OK || x->debug)) x->emit(x, status, category, message);
}

static void vlog(const ModelLogger *log, ModelStatus status, const char *category, const char *prefix,
                 const char *fmt, va_list ap) {
    char msg[1024];
    int k = prefix ? snprintf(msg, sizeof msg, "%s: ", prefix) : 0;
    if (k < 0 || (size_t)k >= sizeof msg) k = 0;
    vsnprintf(msg + k, sizeof msg - (size_t)k, fmt, ap);
    if (log && log->fn) log->fn(log->env, status, category, msg);
}

void model_log(const ModelLogger *log, ModelStatus status, const char *category, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(log, status, category, NULL, fmt, ap);
    va_end(ap);
}

ModelStatus model_error(const ModelLogger *log, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(log, MODEL_ERROR, "logStatusError", NULL, fmt, ap);
    va_end(ap);
    return MODEL_ERROR;
}

void fmu_log(const FmuInstance *x, ModelStatus status, const char *category, const char *fn, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(&x->model_log, status, category, fn, fmt, ap);
    va_end(ap);
}

ModelStatus fmu_error(const FmuInstance *x, const char *fn, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(&x->model_log, MODEL_ERROR, "logStatusError", fn, fmt, ap);
    va_end(ap);
    return MODEL_ERROR;
}

static void model_log_sink(void *env, ModelStatus status, const char *category, const char *message) {
    deliver((const FmuInstance *)env, status, category, message);
}

/* ---------------------------------------------------------------- instances and the state machine */

FmuInstance *fmu_instance(void *c) {
    FmuInstance *x = c;
    return (x && x->magic == INSTANCE_MAGIC) ? x : NULL;
}

FmuInstance *fmu_enter(void *c, const char *fn, unsigned phases) {
    FmuInstance *x = fmu_instance(c);
    if (x && !(phases & FMU_MASK(x->phase))) {
        fmu_error(x, fn, "not allowed in state %s", PHASE_NAME[x->phase]);
        return NULL;
    }
    return x;
}

FmuInstance *fmu_instantiate(const char *fn, const char *instance_name, const char *token, const char *resource_dir,
                             bool logging_on, FmuEmitFn emit, FmuCallback logger, void *logger_env,
                             const char *refusal) {
    FmuInstance *x = calloc(1, sizeof(FmuInstance));
    if (x == NULL) return NULL;
    x->magic = INSTANCE_MAGIC;
    snprintf(x->name, sizeof x->name, "%s", instance_name ? instance_name : "");
    x->emit = emit;
    x->logger = logger;
    x->logger_env = logger_env;
    x->debug = logging_on;
    x->phase = PHASE_INSTANTIATED;
    x->model_log = (ModelLogger){model_log_sink, x};
    if (instance_name == NULL || instance_name[0] == '\0')
        fmu_error(x, fn, "instanceName must be a non-empty string");
    else if (refusal)
        fmu_error(x, fn, "%s", refusal);
    else if (token == NULL || strcmp(token, FMU_INSTANTIATION_TOKEN) != 0)
        fmu_error(x, fn, TOKEN_NAME " %s does not match this binary's " FMU_INSTANTIATION_TOKEN
                  " (modelDescription.xml of another build?)", token ? token : "NULL");
    else if ((x->model = model_create(resource_dir, &x->model_log)) != NULL)
        return x;
    x->magic = 0;
    free(x);
    return NULL;
}

static void free_states(FmuInstance *x);

void fmu_free(void *c) {
    FmuInstance *x = fmu_instance(c);
    if (x == NULL) return;
    free_states(x);
    model_free(x->model);
    x->magic = 0;
    free(x);
}

ModelStatus fmu_set_debug_logging(void *c, const char *fn, bool on, size_t n_categories, const void *categories) {
    FmuInstance *x = fmu_instance(c);
    if (x == NULL) return MODEL_ERROR;
    if (n_categories > 0 && categories == NULL)
        return fmu_error(x, fn, "categories is NULL but nCategories = %zu", n_categories);
    x->debug = on;
    return MODEL_OK;
}

ModelStatus fmu_setup_experiment(void *c, const char *fn, double start_time_s, bool stop_time_defined,
                                 double stop_time_s) {
    FmuInstance *x = fmu_enter(c, fn, FMU_MASK(PHASE_INSTANTIATED));
    if (x == NULL) return MODEL_ERROR;
    if (!isfinite(start_time_s)) return fmu_error(x, fn, "startTime = %g must be finite", start_time_s);
    if (stop_time_defined && !(stop_time_s >= start_time_s))
        return fmu_error(x, fn, "stopTime = %g must be >= startTime = %g", stop_time_s, start_time_s);
    x->start_time_s = start_time_s;
    return MODEL_OK;
}

ModelStatus fmu_enter_initialization(void *c, const char *fn) {
    FmuInstance *x = fmu_enter(c, fn, FMU_MASK(PHASE_INSTANTIATED));
    if (x == NULL) return MODEL_ERROR;
    ModelStatus st = model_enter_initialization(x->model, x->start_time_s);
    if (st <= MODEL_WARNING) x->phase = PHASE_INITIALIZATION;
    return st;
}

ModelStatus fmu_exit_initialization(void *c, const char *fn) {
    FmuInstance *x = fmu_enter(c, fn, FMU_MASK(PHASE_INITIALIZATION));
    if (x == NULL) return MODEL_ERROR;
    ModelStatus st = model_exit_initialization(x->model);
    if (st <= MODEL_WARNING) x->phase = PHASE_STEP;
    return st;
}

ModelStatus fmu_terminate(void *c, const char *fn) {
    FmuInstance *x = fmu_enter(c, fn, FMU_MASK(PHASE_INITIALIZATION) | FMU_MASK(PHASE_STEP));
    if (x == NULL) return MODEL_ERROR;
    x->phase = PHASE_TERMINATED;
    return MODEL_OK;
}

ModelStatus fmu_reset(void *c, const char *fn) {
    FmuInstance *x = fmu_enter(c, fn, FMU_ANY_PHASE);
    if (x == NULL) return MODEL_ERROR;
    x->phase = PHASE_INSTANTIATED;
    x->start_time_s = 0.0;
    return model_reset(x->model);
}

ModelStatus fmu_do_step(void *c, const char *fn, double current_s, double step_s) {
    FmuInstance *x = fmu_enter(c, fn, FMU_MASK(PHASE_STEP));
    return x ? model_do_step(x->model, current_s, step_s) : MODEL_ERROR;
}

ModelStatus fmu_last_successful_time(void *c, const char *fn, double *time_s) {
    FmuInstance *x = fmu_enter(c, fn, FMU_MASK(PHASE_STEP) | FMU_MASK(PHASE_TERMINATED));
    if (x == NULL) return MODEL_ERROR;
    if (time_s == NULL) return fmu_error(x, fn, "the value pointer is NULL");
    *time_s = model_time(x->model);
    return MODEL_OK;
}

/* ---------------------------------------------------------------- variables */

static FmuInstance *enter_values(void *c, const char *fn, unsigned phases, const ValueReference vr[], size_t n_vr,
                                 const void *values, size_t n_values) {
    FmuInstance *x = fmu_enter(c, fn, phases);
    if (x == NULL) return NULL;
    if (n_vr > 0 && (vr == NULL || values == NULL)) {
        fmu_error(x, fn, "value references or values are NULL with nValueReferences = %zu", n_vr);
        return NULL;
    }
    if (n_values != n_vr) {
        fmu_error(x, fn, "nValues = %zu must equal nValueReferences = %zu (all variables are scalars)", n_values,
                  n_vr);
        return NULL;
    }
    return x;
}

ModelStatus fmu_get(void *c, const char *fn, const ValueReference vr[], size_t n_vr, void *values, size_t n_values,
                    FmuValueType type) {
    FmuInstance *x = enter_values(c, fn, FMU_MASK(PHASE_INITIALIZATION) | FMU_MASK(PHASE_STEP) |
                                  FMU_MASK(PHASE_TERMINATED), vr, n_vr, values, n_values);
    if (x == NULL) return MODEL_ERROR;
    if (x->phase == PHASE_INITIALIZATION) model_update_initial_outputs(x->model);
    ModelStatus worst = MODEL_OK;
    for (size_t i = 0; i < n_vr; i++) {
        ModelStatus st;
        if (type == FMU_FLOAT64) {
            double v = 0.0;
            st = model_get_float64(x->model, vr[i], &v);
            ((double *)values)[i] = v;
        } else if (type == FMU_INT32) {
            int32_t v = 0;
            st = model_get_int32(x->model, vr[i], &v);
            ((int32_t *)values)[i] = v;
        } else {
            bool v = false;
            st = model_get_boolean(x->model, vr[i], &v);
            if (type == FMU_BOOLEAN) ((bool *)values)[i] = v;
            else ((int *)values)[i] = v;
        }
        if (st > worst) worst = st;
    }
    return worst;
}

ModelStatus fmu_set(void *c, const char *fn, const ValueReference vr[], size_t n_vr, const void *values,
                    size_t n_values, FmuValueType type) {
    FmuInstance *x = enter_values(c, fn, FMU_MASK(PHASE_INSTANTIATED) | FMU_MASK(PHASE_INITIALIZATION) |
                                  FMU_MASK(PHASE_STEP), vr, n_vr, values, n_values);
    if (x == NULL) return MODEL_ERROR;
    ModelStatus worst = MODEL_OK;
    /* pass 0 checks every element (each refusal logged), pass 1 stores them only if none was refused */
    for (int store = 0; store <= 1 && worst <= MODEL_WARNING; store++) {
        for (size_t i = 0; i < n_vr; i++) {
            ModelStatus st;
            if (type == FMU_FLOAT64)
                st = model_set_float64(x->model, vr[i], ((const double *)values)[i], x->phase, store);
            else if (type == FMU_INT32)
                st = model_set_int32(x->model, vr[i], ((const int32_t *)values)[i], x->phase, store);
            else if (type == FMU_BOOLEAN)
                st = model_set_boolean(x->model, vr[i], ((const bool *)values)[i], x->phase, store);
            else
                st = model_set_boolean(x->model, vr[i], ((const int *)values)[i] != 0, x->phase, store);
            if (st > worst) worst = st;
        }
    }
    if (worst > MODEL_WARNING && n_vr > 1)
        fmu_error(x, fn, "nothing of the %zu values was stored (a refused vector set stores none)", n_vr);
    return worst;
}

ModelStatus fmu_no_variables(void *c, const char *fn, size_t n_vr, const char *type_name) {
    FmuInstance *x = fmu_instance(c);
    if (x == NULL) return MODEL_ERROR;
    return n_vr == 0 ? MODEL_OK : fmu_error(x, fn, "this FMU has no %s variables", type_name);
}

ModelStatus fmu_unsupported(void *c, const char *fn) {
    FmuInstance *x = fmu_instance(c);
    if (x == NULL) return MODEL_ERROR;
    return fmu_error(x, fn, "not supported by this FMU (see the capability flags in modelDescription.xml)");
}

/* ---------------------------------------------------------------- FMU state */

#define STATE_MAGIC 0x46535431u    /* "FST1": an FmuState object of ours */
#define STATE_FORMAT 1u            /* the envelope's layout version */
static const char STATE_TAG[8] = {'R', 'B', 'F', 'M', 'U', 'S', 'T', '1'};

/* The envelope: fixed offsets, native byte order (another order fails the tag or the checksum). */
enum {
    OFF_TAG = 0,         /* 8 bytes */
    OFF_FORMAT = 8,      /* uint32 */
    OFF_FMI = 12,        /* uint32: 2 or 3 */
    OFF_MODEL = 16,      /* 64 bytes, NUL padded: the model identifier */
    OFF_TOKEN = 80,      /* 64 bytes, NUL padded: the instantiation token */
    OFF_SIZE = 144,      /* uint64: header + payload */
    OFF_CHECKSUM = 152,  /* uint64: FNV-1a 64 over everything but this field */
    OFF_PHASE = 160,     /* uint32 */
    OFF_START = 168,     /* double: the experiment's start time */
    HEADER_SIZE = 176
};

typedef struct FmuState FmuState;
struct FmuState {
    unsigned magic;
    FmuInstance *owner;
    struct FmuState *next;
    size_t size;
    unsigned char *bytes;
};

static uint64_t fnv1a(uint64_t h, const unsigned char *p, size_t n) {
    for (size_t i = 0; i < n; i++) h = (h ^ p[i]) * 0x100000001b3ull;
    return h;
}

static uint64_t checksum(const unsigned char *b, size_t size) {
    uint64_t h = fnv1a(0xcbf29ce484222325ull, b, OFF_CHECKSUM);
    return fnv1a(h, b + OFF_CHECKSUM + 8, size - OFF_CHECKSUM - 8);
}

static void put_text(unsigned char *b, size_t off, const char *s) {
    memset(b + off, 0, 64);
    memcpy(b + off, s, strlen(s) < 63 ? strlen(s) : 63);
}

static FmuState *state_of(void *p) {
    FmuState *s = p;
    return (s && s->magic == STATE_MAGIC) ? s : NULL;
}

static ModelStatus write_state(FmuInstance *x, const char *fn, FmuState *s) {
    size_t payload = model_state_size(x->model);
    size_t size = HEADER_SIZE + payload;
    unsigned char *b = realloc(s->bytes, size);
    if (b == NULL) return fmu_error(x, fn, "out of memory for an FMU state of %zu bytes", size);
    s->bytes = b;
    s->size = size;
    memset(b, 0, HEADER_SIZE);
    memcpy(b + OFF_TAG, STATE_TAG, sizeof STATE_TAG);
    uint32_t u = STATE_FORMAT;
    memcpy(b + OFF_FORMAT, &u, 4);
    u = FMU_FMI_VERSION;
    memcpy(b + OFF_FMI, &u, 4);
    put_text(b, OFF_MODEL, FMU_MODEL_IDENTIFIER);
    put_text(b, OFF_TOKEN, FMU_INSTANTIATION_TOKEN);
    uint64_t n = size;
    memcpy(b + OFF_SIZE, &n, 8);
    u = (uint32_t)x->phase;
    memcpy(b + OFF_PHASE, &u, 4);
    memcpy(b + OFF_START, &x->start_time_s, 8);
    model_state_write(x->model, b + HEADER_SIZE);
    uint64_t h = checksum(b, size);
    memcpy(b + OFF_CHECKSUM, &h, 8);
    return MODEL_OK;
}

/* The reason bytes are not a state this binary can set, or NULL. */
static const char *envelope_problem(const unsigned char *b, size_t size, char *why, size_t n) {
    uint32_t format, fmi, phase;
    uint64_t total, sum;
    char model[64], token[64];
    if (b == NULL) return "the serialized state is NULL";
    if (size < HEADER_SIZE) {
        snprintf(why, n, "%zu bytes are too few for an FMU state (the header alone has %d)", size, (int)HEADER_SIZE);
        return why;
    }
    if (memcmp(b + OFF_TAG, STATE_TAG, sizeof STATE_TAG) != 0) return "not an FMU state of this FMU layer (bad tag)";
    memcpy(&format, b + OFF_FORMAT, 4);
    memcpy(&fmi, b + OFF_FMI, 4);
    memcpy(&total, b + OFF_SIZE, 8);
    memcpy(&sum, b + OFF_CHECKSUM, 8);
    memcpy(&phase, b + OFF_PHASE, 4);
    memcpy(model, b + OFF_MODEL, 64);
    memcpy(token, b + OFF_TOKEN, 64);
    model[63] = token[63] = '\0';
    if (format != STATE_FORMAT) {
        snprintf(why, n, "state format %u, this FMU reads format %u", format, STATE_FORMAT);
        return why;
    }
    if (strcmp(model, FMU_MODEL_IDENTIFIER) != 0) {
        snprintf(why, n, "a state of FMU '%.63s', this is '%s'", model, FMU_MODEL_IDENTIFIER);
        return why;
    }
    if (fmi != FMU_FMI_VERSION || strcmp(token, FMU_INSTANTIATION_TOKEN) != 0) {
        snprintf(why, n, "a state of another build or version of %s (FMI %u, token %.63s; this binary: FMI %d, %s)",
                 FMU_MODEL_IDENTIFIER, fmi, token, FMU_FMI_VERSION, FMU_INSTANTIATION_TOKEN);
        return why;
    }
    if (total != size) {
        snprintf(why, n, "the state says it has %llu bytes, %zu were given (truncated or padded)",
                 (unsigned long long)total, size);
        return why;
    }
    if (sum != checksum(b, size)) return "checksum mismatch: the state is corrupted";
    if (phase > PHASE_TERMINATED) return "the state names no FMI phase of this FMU";
    return NULL;
}

static FmuState *new_state(FmuInstance *x, const char *fn) {
    FmuState *s = calloc(1, sizeof *s);
    if (s == NULL) {
        fmu_error(x, fn, "out of memory for an FMU state");
        return NULL;
    }
    s->magic = STATE_MAGIC;
    s->owner = x;
    s->next = x->states;
    x->states = s;
    return s;
}

static void unlink_free(FmuState *s) {
    FmuState **p = &s->owner->states;
    while (*p && *p != s) p = &(*p)->next;
    if (*p) *p = s->next;
    s->magic = 0;
    free(s->bytes);
    free(s);
}

static void free_states(FmuInstance *x) {
    while (x->states) unlink_free(x->states);
}

/* The caller's earlier state to overwrite (*state non-NULL) or a new one; NULL with a logged reason. */
static FmuState *target_state(FmuInstance *x, const char *fn, void **state) {
    if (state == NULL) {
        fmu_error(x, fn, "the FMUstate argument is NULL");
        return NULL;
    }
    if (*state == NULL) return new_state(x, fn);
    FmuState *s = state_of(*state);
    if (s == NULL) fmu_error(x, fn, "*FMUstate is neither NULL nor an FMU state of this FMU");
    return s;
}

ModelStatus fmu_get_state(void *c, const char *fn, void **state) {
    FmuInstance *x = fmu_enter(c, fn, FMU_ANY_PHASE);
    if (x == NULL) return MODEL_ERROR;
    FmuState *s = target_state(x, fn, state);
    if (s == NULL) return MODEL_ERROR;
    ModelStatus st = write_state(x, fn, s);
    if (st <= MODEL_WARNING) *state = s;
    else if (*state == NULL) unlink_free(s);
    return st;
}

ModelStatus fmu_set_state(void *c, const char *fn, void *state) {
    char why[512];
    FmuInstance *x = fmu_enter(c, fn, FMU_ANY_PHASE);
    if (x == NULL) return MODEL_ERROR;
    FmuState *s = state_of(state);
    if (s == NULL) return fmu_error(x, fn, "the argument is not an FMU state of this FMU (NULL, freed or foreign)");
    const char *problem = envelope_problem(s->bytes, s->size, why, sizeof why);
    if (problem) return fmu_error(x, fn, "state refused: %s", problem);
    uint32_t phase;
    double start;
    memcpy(&phase, s->bytes + OFF_PHASE, 4);
    memcpy(&start, s->bytes + OFF_START, 8);
    ModelStatus st = model_state_read(x->model, s->bytes + HEADER_SIZE, s->size - HEADER_SIZE);
    if (st > MODEL_WARNING) return st;
    x->phase = (ModelPhase)phase;
    x->start_time_s = start;
    fmu_log(x, MODEL_OK, "logEvents", fn, "state restored: %s at t = %.17g s", PHASE_NAME[phase],
            model_time(x->model));
    return st;
}

ModelStatus fmu_free_state(void *c, const char *fn, void **state) {
    FmuInstance *x = fmu_instance(c);
    if (x == NULL) return MODEL_ERROR;
    if (state == NULL) return fmu_error(x, fn, "the FMUstate argument is NULL");
    if (*state == NULL) return MODEL_OK; /* FMI: freeing NULL does nothing */
    FmuState *s = state_of(*state);
    if (s == NULL) return fmu_error(x, fn, "*FMUstate is not an FMU state of this FMU (freed twice or foreign)");
    unlink_free(s);
    *state = NULL;
    return MODEL_OK;
}

ModelStatus fmu_serialized_state_size(void *c, const char *fn, void *state, size_t *size) {
    FmuInstance *x = fmu_instance(c);
    if (x == NULL) return MODEL_ERROR;
    FmuState *s = state_of(state);
    if (s == NULL) return fmu_error(x, fn, "the argument is not an FMU state of this FMU (NULL, freed or foreign)");
    if (size == NULL) return fmu_error(x, fn, "the size pointer is NULL");
    *size = s->size;
    return MODEL_OK;
}

ModelStatus fmu_serialize_state(void *c, const char *fn, void *state, unsigned char *bytes, size_t size) {
    FmuInstance *x = fmu_instance(c);
    if (x == NULL) return MODEL_ERROR;
    FmuState *s = state_of(state);
    if (s == NULL) return fmu_error(x, fn, "the argument is not an FMU state of this FMU (NULL, freed or foreign)");
    if (bytes == NULL) return fmu_error(x, fn, "the byte buffer is NULL");
    if (size != s->size)
        return fmu_error(x, fn, "size = %zu, but this state serializes to %zu bytes (SerializedFMUstateSize)", size,
                         s->size);
    memcpy(bytes, s->bytes, s->size);
    return MODEL_OK;
}

ModelStatus fmu_deserialize_state(void *c, const char *fn, const unsigned char *bytes, size_t size, void **state) {
    char why[512];
    FmuInstance *x = fmu_instance(c);
    if (x == NULL) return MODEL_ERROR;
    const char *problem = envelope_problem(bytes, size, why, sizeof why);
    if (problem) return fmu_error(x, fn, "state refused: %s", problem);
    FmuState *s = target_state(x, fn, state);
    if (s == NULL) return MODEL_ERROR;
    unsigned char *b = realloc(s->bytes, size);
    if (b == NULL) {
        if (*state == NULL) unlink_free(s);
        return fmu_error(x, fn, "out of memory for an FMU state of %zu bytes", size);
    }
    memcpy(b, bytes, size);
    s->bytes = b;
    s->size = size;
    *state = s;
    return MODEL_OK;
}

/* ---------------------------------------------------------------- resources */

static int hex_value(char ch) {
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

bool fmu_file_uri_to_path(const char *uri, char *out, size_t n) {
    const char *p;
    if (uri == NULL || n == 0) return false;
    if (strncmp(uri, "file://localhost/", 17) == 0) p = uri + 16;
    else if (strncmp(uri, "file:///", 8) == 0) p = uri + 7;
    else if (strncmp(uri, "file:/", 6) == 0) p = uri + 5;
    else return false;
    size_t j = 0;
    for (; *p && j + 1 < n; p++) {
        if (*p == '%' && hex_value(p[1]) >= 0 && hex_value(p[2]) >= 0) {
            out[j++] = (char)(hex_value(p[1]) * 16 + hex_value(p[2]));
            p += 2;
        } else {
            out[j++] = *p;
        }
    }
    out[j] = '\0';
    return true;
}
