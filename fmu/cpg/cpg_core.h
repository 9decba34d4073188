/* SpikingCPG model core, independent of the FMI version: state machine, variables, IFA network step,
 * low-pass filter and servo mapping. The FMI 2.0 / 3.0 entry points (fmi2.c, fmi3.c) are thin adapters.
 *
 * The network's shape (neurons, edges, joints, value references, start values) comes from the header
 * cpg_model.h that fmu/cpg/build.py generates from a parameter file; the arithmetic is a line-by-line
 * port of controller/ifa.py's compiled per-network step (_cross, _project, _events, _finish_start, the
 * integrator Stepper runs) and controller/servo_out.py + controller/loop.py's ServoMapper, so the FMU gives the same spikes and pulses as the Python controller. */
#ifndef CPG_CORE_H
#define CPG_CORE_H

#include <stddef.h>
#include <stdint.h>

typedef enum { CPG_OK = 0, CPG_WARNING = 1, CPG_ERROR = 3 } CpgStatus;

typedef enum {
    CPG_INSTANTIATED = 0, /* after instantiate / reset: parameters may be set */
    CPG_INIT_MODE,        /* between enter/exitInitializationMode */
    CPG_STEP_MODE,        /* initialised: doStep allowed */
    CPG_TERMINATED
} CpgState; /* an error leaves the state as it was: the call can be repeated with good arguments */

/* Message sink: the FMI adapter forwards it to the importer's logger callback. */
typedef void (*CpgLogFn)(void *env, CpgStatus status, const char *category, const char *message);

typedef struct Cpg Cpg;

Cpg *cpg_new(const char *instance_name, CpgLogFn log, void *log_env, int debug_logging);
void cpg_free(Cpg *m);
CpgState cpg_state(const Cpg *m);
const char *cpg_instance_name(const Cpg *m);
void cpg_set_debug_logging(Cpg *m, int on);
double cpg_time_s(const Cpg *m); /* the FMU's current time */

/* Log an error naming the function (always delivered, whatever the debug-logging flag). */
void cpg_error(Cpg *m, const char *func, const char *fmt, ...);

/* True when `func` may be called in the current state (bit mask of CpgState values); otherwise logs why. */
int cpg_allowed(Cpg *m, const char *func, unsigned state_mask);
#define CPG_MASK(s) (1u << (s))

CpgStatus cpg_enter_init(Cpg *m, double start_time_s);
CpgStatus cpg_exit_init(Cpg *m);
CpgStatus cpg_do_step(Cpg *m, double current_s, double step_s);
CpgStatus cpg_terminate(Cpg *m);
CpgStatus cpg_reset(Cpg *m);

/* Variable access by value reference; the adapters loop over arrays. `func` names the caller in messages. */
CpgStatus cpg_get_real(Cpg *m, const char *func, uint32_t vr, double *value);
CpgStatus cpg_set_real(Cpg *m, const char *func, uint32_t vr, double value);
CpgStatus cpg_get_int(Cpg *m, const char *func, uint32_t vr, int32_t *value);
CpgStatus cpg_set_int(Cpg *m, const char *func, uint32_t vr, int32_t value);

#endif
