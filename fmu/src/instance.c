/* The FMU instance both FMI layers share: see instance.h. */
#include "instance.h"

#include <math.h>
#include <stdarg.h>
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

void fmu_free(void *c) {
    FmuInstance *x = fmu_instance(c);
    if (x == NULL) return;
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
    for (size_t i = 0; i < n_vr; i++) {
        ModelStatus st;
        if (type == FMU_FLOAT64) st = model_set_float64(x->model, vr[i], ((const double *)values)[i], x->phase);
        else if (type == FMU_INT32) st = model_set_int32(x->model, vr[i], ((const int32_t *)values)[i], x->phase);
        else if (type == FMU_BOOLEAN) st = model_set_boolean(x->model, vr[i], ((const bool *)values)[i], x->phase);
        else st = model_set_boolean(x->model, vr[i], ((const int *)values)[i] != 0, x->phase);
        if (st > worst) worst = st;
    }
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
