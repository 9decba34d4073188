/* The FMU instance both FMI layers (fmi2Functions.c, fmi3Functions.c) share, over the model interface (model.h):
 * instance bookkeeping, the call-order state machine, logging, argument checks and the per-type array loops.
 * The FMI layers only map their signatures onto these and handle what is particular to their FMI version.
 *
 * Every entry point takes the importer's instance pointer as given: NULL or a pointer that is not one of our
 * instances is refused (MODEL_ERROR) without being dereferenced beyond its magic number.
 */
#ifndef FMU_INSTANCE_H
#define FMU_INSTANCE_H

#include <stdbool.h>
#include <stddef.h>

#include "model.h"

typedef struct FmuInstance FmuInstance;

/* Hands one message to the importer's logger (the FMI version's callback, stored in the instance). */
typedef void (*FmuEmitFn)(const FmuInstance *x, ModelStatus status, const char *category, const char *message);

typedef void (*FmuCallback)(void); /* the importer's logger, cast back to its type by the FMI layer's FmuEmitFn */

struct FmuInstance {
    unsigned magic;
    char name[128];
    FmuEmitFn emit;
    FmuCallback logger;
    void *logger_env;
    bool debug;          /* deliver MODEL_OK (event) messages */
    ModelPhase phase;
    double start_time_s;
    ModelLogger model_log;
    Model *model;
    struct FmuState *states; /* the FMU states this instance handed out (freed with it) */
};

#define FMU_MASK(phase) (1u << (phase))
#define FMU_ANY_PHASE (FMU_MASK(PHASE_INSTANTIATED) | FMU_MASK(PHASE_INITIALIZATION) | FMU_MASK(PHASE_STEP) | \
                       FMU_MASK(PHASE_TERMINATED))

/* The instance behind an importer's pointer, or NULL. */
FmuInstance *fmu_instance(void *c);
/* The instance if `fn` may be called in its phase (a bit mask of FMU_MASK), else NULL (logged when not allowed). */
FmuInstance *fmu_enter(void *c, const char *fn, unsigned phases);

/* A new instance in PHASE_INSTANTIATED, or NULL with the reason logged. `refusal`: the FMI layer's own reason to
 * refuse (an interface type or option this FMU lacks), or NULL. */
FmuInstance *fmu_instantiate(const char *fn, const char *instance_name, const char *token, const char *resource_dir,
                             bool logging_on, FmuEmitFn emit, FmuCallback logger, void *logger_env,
                             const char *refusal);
void fmu_free(void *c);

/* Logs "fn: message" through the instance's logger; fmu_error logs at MODEL_ERROR and returns MODEL_ERROR. */
void fmu_log(const FmuInstance *x, ModelStatus status, const char *category, const char *fn, const char *fmt, ...)
    __attribute__((format(printf, 5, 6)));
ModelStatus fmu_error(const FmuInstance *x, const char *fn, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

/* The FMI operations, each checking the instance, the phase and its arguments first. */
ModelStatus fmu_set_debug_logging(void *c, const char *fn, bool on, size_t n_categories, const void *categories);
/* The experiment's start time (FMI 2 setupExperiment; FMI 3 passes it to enterInitializationMode), then
 * initialization mode from it. */
ModelStatus fmu_setup_experiment(void *c, const char *fn, double start_time_s, bool stop_time_defined,
                                 double stop_time_s);
ModelStatus fmu_enter_initialization(void *c, const char *fn);
ModelStatus fmu_exit_initialization(void *c, const char *fn);
ModelStatus fmu_terminate(void *c, const char *fn);
ModelStatus fmu_reset(void *c, const char *fn);
ModelStatus fmu_do_step(void *c, const char *fn, double current_s, double step_s);
/* The model's time, for FMI 2's fmi2LastSuccessfulTime and FMI 3's lastSuccessfulTime. */
ModelStatus fmu_last_successful_time(void *c, const char *fn, double *time_s);

/* The C type of a value array (FMI 2 Boolean is an int, FMI 3 Boolean a bool). */
typedef enum { FMU_FLOAT64, FMU_INT32, FMU_BOOLEAN_INT, FMU_BOOLEAN } FmuValueType;

/* Get or set n_vr values of one type; n_values (FMI 3) must equal n_vr, all variables being scalars. Every value
 * reference is tried; the result is the worst status. */
ModelStatus fmu_get(void *c, const char *fn, const ValueReference vr[], size_t n_vr, void *values, size_t n_values,
                    FmuValueType type);
ModelStatus fmu_set(void *c, const char *fn, const ValueReference vr[], size_t n_vr, const void *values,
                    size_t n_values, FmuValueType type);
/* FMU state (fmi2/fmi3 Get, Set, Free, SerializedSize, Serialize, Deserialize). A state is the serialized form
 * itself: a versioned envelope (model identifier, instantiation token, FMI phase, start time, size, checksum) around
 * the model's bytes (model_state_write), so Get/Set and Serialize/Deserialize share one checked path. A state from
 * another FMU, another build or version of this one, a truncated or corrupted one, or a pointer that is not one of
 * our states is refused with MODEL_ERROR and a logged reason. get: *state NULL gets a new state, else the caller's
 * earlier state is overwritten. */
ModelStatus fmu_get_state(void *c, const char *fn, void **state);
ModelStatus fmu_set_state(void *c, const char *fn, void *state);
ModelStatus fmu_free_state(void *c, const char *fn, void **state);
ModelStatus fmu_serialized_state_size(void *c, const char *fn, void *state, size_t *size);
ModelStatus fmu_serialize_state(void *c, const char *fn, void *state, unsigned char *bytes, size_t size);
ModelStatus fmu_deserialize_state(void *c, const char *fn, const unsigned char *bytes, size_t size, void **state);

/* A getter or setter of a type the FMU has no variables of: fine for no value references, else an error. */
ModelStatus fmu_no_variables(void *c, const char *fn, size_t n_vr, const char *type_name);
/* A function the capability flags exclude: an error naming it. */
ModelStatus fmu_unsupported(void *c, const char *fn);

/* file:///abs, file:/abs or file://localhost/abs (percent-decoded) -> /abs in out; false if not such a URI. */
bool fmu_file_uri_to_path(const char *uri, char *out, size_t n);

#endif
