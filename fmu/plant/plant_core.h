/* RedBot plant core shared by the FMI 2.0 and FMI 3.0 entry points (fmi2_plant.c, fmi3_plant.c).
 *
 * The MuJoCo model is built exactly as plant/model.py builds it: parse resources/redbot.xml (the same file the
 * Python plant reads), delete the variant's elements (tables in the generated variants.h, written from
 * plant/model.py at build time), hold the torso at boom_pitch_rad for the boom root, set the physics step, compile.
 * The servo model is servo.c (a port of plant/servo.py). Stepping follows plant/mujoco_plant.py: per physics step
 * servo_step -> ctrl and actuator power -> mj_step.
 *
 * Every function returns CORE_OK / CORE_WARNING / CORE_ERROR (numerically fmi2Status = fmi3Status) and reports
 * each problem through the log callback; bad values are refused before they reach the model.
 */
#ifndef REDBOT_PLANT_CORE_H
#define REDBOT_PLANT_CORE_H

#include <mujoco/mujoco.h>

#include "servo.h"
#include "vr.h"

enum { CORE_OK = 0, CORE_WARNING = 1, CORE_DISCARD = 2, CORE_ERROR = 3, CORE_FATAL = 4 };

typedef void (*core_log_fn)(void *env, int status, const char *category, const char *message);

typedef struct {
    /* parameters */
    double physics_dt_s;
    int root;               /* 0 boom, 1 planar */
    int ankles_driven;
    ServoParams sp;
    ServoCal cal[N_SERVO_VARS];
    int command_mode;       /* 0 held, 1 counted */
    /* inputs */
    double pulse_us[N_SERVO_VARS];
    int enabled[N_SERVO_VARS];
    int command_seq, last_seq, force_safe;
    long long inputs_rejected;
    /* model */
    char resource_dir[4096];
    mjModel *m;
    mjData *d;
    ServoArray *servos;
    int n_servo;
    int slot_of[N_SERVO_VARS];  /* model servo i -> variable slot */
    int servo_of[N_SERVO_VARS]; /* variable slot -> model servo index or -1 */
    int act[N_SERVO_VARS], qadr[N_SERVO_VARS], dadr[N_SERVO_VARS], bit[N_SERVO_VARS];
    int torso, hip_site, floor_geom, feet[2];
    long long steps;
    double x0_m, start_time_s;
    int bad_qacc_seen;
    /* logging */
    core_log_fn log;
    void *log_env;
    int debug;
} PlantCore;

/* Start values, no model. resource_dir: native directory holding redbot.xml (may be NULL: fails at load). */
void core_init(PlantCore *c, const char *resource_dir, core_log_fn log, void *log_env);
/* Back to start values (FMI reset); frees the model. */
void core_reset(PlantCore *c);
void core_free(PlantCore *c);
/* Build the model and servos from the parameters and reset to time start_time_s. */
int core_load(PlantCore *c);
int core_loaded(const PlantCore *c);
int core_do_step(PlantCore *c, double t_s, double h_s);

/* Getters/setters per FMI base type. `can_set_params`: fixed parameters may still change (before the end of
 * initialization). A value reference of another type, or an unknown one, is an error. */
int core_get_real(PlantCore *c, unsigned vr, double *v);
int core_set_real(PlantCore *c, unsigned vr, double v, int can_set_params);
int core_get_int(PlantCore *c, unsigned vr, int *v);
int core_set_int(PlantCore *c, unsigned vr, int v, int can_set_params);
int core_get_bool(PlantCore *c, unsigned vr, int *v);
int core_set_bool(PlantCore *c, unsigned vr, int v, int can_set_params);

void core_logf(PlantCore *c, int status, const char *category, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));

#endif
