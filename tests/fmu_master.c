/* A small FMI co-simulation master of our own in C (not fmpy): loads an FMU's binary with dlopen, runs it over a
 * given input schedule and exercises the FMU state, for tests/test_fmu_state.py (compiled there with -DFMI=2 or 3
 * against the official headers fmpy ships; also run under valgrind).
 *
 *   fmu_master BINARY TOKEN RESOURCES STEP_S N INPUT_VRS OUTPUT_VRS SCHEDULE [STATE_IN]
 *
 * INPUT_VRS / OUTPUT_VRS: comma-separated Real value references ("-" for none). SCHEDULE: a file of 2 N rows of
 * doubles, one per input, the values set before each step. The run: initialize at t = 0, N steps, get the state
 * and serialize it, N more steps (A), set the state, N steps (B), then a fresh instance, only instantiated, that
 * deserializes and sets the state and steps N (C); with STATE_IN a fourth fresh instance does the same from those
 * bytes (D, e.g. a state fmpy serialized in another process). Prints, per run, one line per step of the outputs as
 * C99 hex floats ("A 12 0x1.8p+0 ..."), "equal AB|AC 0|1" and exits 0, or prints "FAIL ..." and exits 1.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if FMI == 2
#include "fmi2Functions.h"
typedef fmi2Component Inst;
typedef fmi2FMUstate State;
#define OK fmi2OK
#else
#include "fmi3Functions.h"
typedef fmi3Instance Inst;
typedef fmi3FMUState State;
#define OK fmi3OK
#endif

#define MAXV 64
static void *lib;
static const char *token, *resources;
static double h;
static int n, n_in, n_out;
static unsigned vr_in[MAXV], vr_out[MAXV];
static double *schedule; /* 2n rows of n_in */

static void *sym(const char *name) {
    void *p = dlsym(lib, name);
    if (!p) {
        printf("FAIL no symbol %s\n", name);
        exit(1);
    }
    return p;
}

static void check(int status, const char *what) {
    if (status != OK) {
        printf("FAIL %s returned %d\n", what, status);
        exit(1);
    }
}

#if FMI == 2
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat, fmi2String fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "[%d] ", st);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
}
static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static Inst instantiate(void) {
    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s", resources);
    Inst c = ((fmi2InstantiateTYPE *)sym("fmi2Instantiate"))("m", fmi2CoSimulation, token, uri, &callbacks, 0, 0);
    if (!c) { printf("FAIL instantiate\n"); exit(1); }
    return c;
}
static void init(Inst c) {
    check(((fmi2SetupExperimentTYPE *)sym("fmi2SetupExperiment"))(c, 0, 0.0, 0.0, 0, 0.0), "setupExperiment");
    check(((fmi2EnterInitializationModeTYPE *)sym("fmi2EnterInitializationMode"))(c), "enterInitializationMode");
    check(((fmi2ExitInitializationModeTYPE *)sym("fmi2ExitInitializationMode"))(c), "exitInitializationMode");
}
static void set_real(Inst c, const double *v) {
    check(((fmi2SetRealTYPE *)sym("fmi2SetReal"))(c, vr_in, (size_t)n_in, v), "setReal");
}
static void get_real(Inst c, double *v) {
    check(((fmi2GetRealTYPE *)sym("fmi2GetReal"))(c, vr_out, (size_t)n_out, v), "getReal");
}
static void do_step(Inst c, double t) { check(((fmi2DoStepTYPE *)sym("fmi2DoStep"))(c, t, h, 1), "doStep"); }
static void get_state(Inst c, State *s) { check(((fmi2GetFMUstateTYPE *)sym("fmi2GetFMUstate"))(c, s), "getState"); }
static void set_state(Inst c, State s) { check(((fmi2SetFMUstateTYPE *)sym("fmi2SetFMUstate"))(c, s), "setState"); }
static void free_state(Inst c, State *s) { check(((fmi2FreeFMUstateTYPE *)sym("fmi2FreeFMUstate"))(c, s), "freeState"); }
static size_t state_size(Inst c, State s) {
    size_t z = 0;
    check(((fmi2SerializedFMUstateSizeTYPE *)sym("fmi2SerializedFMUstateSize"))(c, s, &z), "stateSize");
    return z;
}
static void serialize(Inst c, State s, unsigned char *b, size_t z) {
    check(((fmi2SerializeFMUstateTYPE *)sym("fmi2SerializeFMUstate"))(c, s, (fmi2Byte *)b, z), "serialize");
}
static void deserialize(Inst c, const unsigned char *b, size_t z, State *s) {
    check(((fmi2DeSerializeFMUstateTYPE *)sym("fmi2DeSerializeFMUstate"))(c, (const fmi2Byte *)b, z, s), "deserialize");
}
static void free_instance(Inst c) { ((fmi2FreeInstanceTYPE *)sym("fmi2FreeInstance"))(c); }
#else
static void log_message(fmi3InstanceEnvironment env, fmi3Status st, fmi3String cat, fmi3String msg) {
    fprintf(stderr, "[%d] %s\n", st, msg);
}
static Inst instantiate(void) {
    Inst c = ((fmi3InstantiateCoSimulationTYPE *)sym("fmi3InstantiateCoSimulation"))(
        "m", token, resources, 0, 0, 0, 0, NULL, 0, NULL, log_message, NULL);
    if (!c) { printf("FAIL instantiate\n"); exit(1); }
    return c;
}
static void init(Inst c) {
    check(((fmi3EnterInitializationModeTYPE *)sym("fmi3EnterInitializationMode"))(c, 0, 0.0, 0.0, 0, 0.0), "enterInit");
    check(((fmi3ExitInitializationModeTYPE *)sym("fmi3ExitInitializationMode"))(c), "exitInit");
}
static void set_real(Inst c, const double *v) {
    check(((fmi3SetFloat64TYPE *)sym("fmi3SetFloat64"))(c, vr_in, (size_t)n_in, v, (size_t)n_in), "setFloat64");
}
static void get_real(Inst c, double *v) {
    check(((fmi3GetFloat64TYPE *)sym("fmi3GetFloat64"))(c, vr_out, (size_t)n_out, v, (size_t)n_out), "getFloat64");
}
static void do_step(Inst c, double t) {
    fmi3Boolean ev, term, early;
    fmi3Float64 last;
    check(((fmi3DoStepTYPE *)sym("fmi3DoStep"))(c, t, h, 1, &ev, &term, &early, &last), "doStep");
}
static void get_state(Inst c, State *s) { check(((fmi3GetFMUStateTYPE *)sym("fmi3GetFMUState"))(c, s), "getState"); }
static void set_state(Inst c, State s) { check(((fmi3SetFMUStateTYPE *)sym("fmi3SetFMUState"))(c, s), "setState"); }
static void free_state(Inst c, State *s) { check(((fmi3FreeFMUStateTYPE *)sym("fmi3FreeFMUState"))(c, s), "freeState"); }
static size_t state_size(Inst c, State s) {
    size_t z = 0;
    check(((fmi3SerializedFMUStateSizeTYPE *)sym("fmi3SerializedFMUStateSize"))(c, s, &z), "stateSize");
    return z;
}
static void serialize(Inst c, State s, unsigned char *b, size_t z) {
    check(((fmi3SerializeFMUStateTYPE *)sym("fmi3SerializeFMUState"))(c, s, b, z), "serialize");
}
static void deserialize(Inst c, const unsigned char *b, size_t z, State *s) {
    check(((fmi3DeserializeFMUStateTYPE *)sym("fmi3DeserializeFMUState"))(c, b, z, s), "deserialize");
}
static void free_instance(Inst c) { ((fmi3FreeInstanceTYPE *)sym("fmi3FreeInstance"))(c); }
#endif

static int parse_vrs(const char *s, unsigned *out) {
    int k = 0;
    if (strcmp(s, "-") == 0) return 0;
    for (char *end; *s && k < MAXV; s = *end ? end + 1 : end) out[k++] = (unsigned)strtoul(s, &end, 10);
    return k;
}

/* Steps k0 .. k0 + n - 1; with `label`, prints the outputs after each step and keeps them in rec (n rows). */
static void run(Inst c, int k0, const char *label, double *rec) {
    double out[MAXV];
    for (int k = k0; k < k0 + n; k++) {
        if (n_in) set_real(c, schedule + (size_t)k * (size_t)n_in);
        do_step(c, k * h);
        if (!label) continue;
        get_real(c, out);
        printf("%s %d", label, k);
        for (int i = 0; i < n_out; i++) printf(" %a", out[i]);
        printf("\n");
        memcpy(rec + (size_t)(k - k0) * (size_t)n_out, out, sizeof(double) * (size_t)n_out);
    }
}

/* A fresh instance (only instantiated) takes the state in `bytes` and steps from it. */
static void resume(const unsigned char *bytes, size_t z, const char *label, double *rec) {
    Inst c = instantiate();
    State s = NULL;
    deserialize(c, bytes, z, &s);
    set_state(c, s);
    free_state(c, &s);
    run(c, n, label, rec);
    free_instance(c);
}

static unsigned char *read_file(const char *path, size_t *z) {
    FILE *f = fopen(path, "rb");
    if (!f) { printf("FAIL cannot read %s\n", path); exit(1); }
    fseek(f, 0, SEEK_END);
    *z = (size_t)ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *b = malloc(*z ? *z : 1);
    if (fread(b, 1, *z, f) != *z) { printf("FAIL short read %s\n", path); exit(1); }
    fclose(f);
    return b;
}

int main(int argc, char **argv) {
    if (argc < 9) {
        printf("FAIL usage: %s BINARY TOKEN RESOURCES STEP_S N INPUT_VRS OUTPUT_VRS SCHEDULE [STATE_IN]\n", argv[0]);
        return 1;
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { printf("FAIL dlopen: %s\n", dlerror()); return 1; }
    token = argv[2];
    resources = argv[3];
    h = strtod(argv[4], NULL);
    n = atoi(argv[5]);
    n_in = parse_vrs(argv[6], vr_in);
    n_out = parse_vrs(argv[7], vr_out);
    size_t zs = 0;
    schedule = (double *)(void *)read_file(argv[8], &zs);
    if (zs != sizeof(double) * 2 * (size_t)n * (size_t)n_in) { printf("FAIL schedule has %zu bytes\n", zs); return 1; }
    double *a = calloc((size_t)n * (size_t)n_out, sizeof(double)), *b = calloc((size_t)n * (size_t)n_out, sizeof(double));
    size_t rec_bytes = sizeof(double) * (size_t)n * (size_t)n_out;

    Inst c = instantiate();
    init(c);
    run(c, 0, NULL, NULL);
    State s = NULL;
    get_state(c, &s);
    size_t z = state_size(c, s);
    unsigned char *bytes = malloc(z);
    serialize(c, s, bytes, z);
    run(c, n, "A", a);
    set_state(c, s);
    run(c, n, "B", b);
    printf("equal AB %d\n", memcmp(a, b, rec_bytes) == 0);
    free_state(c, &s);
    free_instance(c);

    resume(bytes, z, "C", b);
    printf("equal AC %d\n", memcmp(a, b, rec_bytes) == 0);
    if (argc > 9) {
        size_t zd = 0;
        unsigned char *other = read_file(argv[9], &zd);
        resume(other, zd, "D", b);
        free(other);
    }
    free(bytes);
    free(a);
    free(b);
    free(schedule);
    return 0; /* the library stays loaded: MuJoCo's process-wide allocations stay reachable until exit */
}
