/* The model interface: what one model (fmu/plant/, fmu/cpg/) implements for the shared FMI 2.0 and FMI 3.0
 * layers (fmu/src/). The layers own the FMI side: instances, the call-order state machine, argument checks,
 * array loops, the importer's logger; a model only sees single values by value reference and its own life cycle.
 *
 * Every function returning ModelStatus reports each problem through the logger it was created with; ModelStatus
 * is numerically fmi2Status / fmi3Status. Exactly one model is linked into an FMU binary, so the names are fixed.
 */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef enum { MODEL_OK = 0, MODEL_WARNING = 1, MODEL_DISCARD = 2, MODEL_ERROR = 3, MODEL_FATAL = 4 } ModelStatus;

/* Where the instance is in the FMI call order (the shared state machine; FMI 2's stepComplete = FMI 3's stepMode). */
typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_STEP, PHASE_TERMINATED } ModelPhase;

typedef uint32_t ValueReference;

/* The message sink a model logs to. Messages of status MODEL_OK are events, delivered only with debug logging on;
 * the rest always. `message` is plain text (no printf format). */
typedef struct {
    void (*fn)(void *env, ModelStatus status, const char *category, const char *message);
    void *env;
} ModelLogger;

/* printf-style helpers over a ModelLogger (implemented by the shared layer). model_error logs at MODEL_ERROR in
 * category logStatusError and returns MODEL_ERROR. */
void model_log(const ModelLogger *log, ModelStatus status, const char *category, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
ModelStatus model_error(const ModelLogger *log, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

typedef struct Model Model; /* defined by the model */

/* A model at its start values. resource_dir: the FMU's resources/ directory as a native path, "" when the importer
 * gave none, NULL when it gave a location that is not a local directory. `log` outlives the model. NULL: refused
 * (with a logged reason) or out of memory. */
Model *model_create(const char *resource_dir, const ModelLogger *log);
void model_free(Model *m);

/* Back to the start values, as just created (FMI reset). */
ModelStatus model_reset(Model *m);

/* Initialization mode begins at start_time_s (finite). Parameters may still change until exit. */
ModelStatus model_enter_initialization(Model *m, double start_time_s);
/* Check the parameters and make the model ready to step. An error leaves the instance in initialization mode. */
ModelStatus model_exit_initialization(Model *m);
/* In initialization mode, before a getter: bring the outputs up to date with the current parameters. */
void model_update_initial_outputs(Model *m);

/* One communication step from current_s (the model's time) over step_s. */
ModelStatus model_do_step(Model *m, double current_s, double step_s);
/* The model's time: start time plus the steps done. */
double model_time(const Model *m);

/* Single values per FMI base type. A value reference of another type, or an unknown one, is an error. Setters get
 * the phase so the model can refuse what may not change in it (fixed parameters after initialization), and `store`:
 * false only checks the value (a refusal is logged and counted as usual), true stores a value that passed the check.
 * The layer checks every element of a vector set before it stores any, so a refused set stores nothing. */
ModelStatus model_get_float64(Model *m, ValueReference vr, double *value);
ModelStatus model_set_float64(Model *m, ValueReference vr, double value, ModelPhase phase, bool store);
ModelStatus model_get_int32(Model *m, ValueReference vr, int32_t *value);
ModelStatus model_set_int32(Model *m, ValueReference vr, int32_t value, ModelPhase phase, bool store);
ModelStatus model_get_boolean(Model *m, ValueReference vr, bool *value);
ModelStatus model_set_boolean(Model *m, ValueReference vr, bool value, ModelPhase phase, bool store);

/* FMU state (get/set/serialize): the model's part of it as plain bytes. The layer (instance.c) wraps them in a
 * versioned envelope naming the model and its instantiation token, with the size and a checksum, and checks that
 * envelope before model_state_read sees the bytes, so a model only ever reads bytes this very build wrote. */
size_t model_state_size(const Model *m);
/* Writes exactly model_state_size(m) bytes. */
void model_state_write(const Model *m, unsigned char *out);
/* Back to the state in `in` (n bytes from model_state_write of this build), parameters and inputs included. A
 * refusal (wrong size, a model that cannot be rebuilt) is an error with a logged reason. */
ModelStatus model_state_read(Model *m, const unsigned char *in, size_t n);

#endif
