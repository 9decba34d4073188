/* RedBotPlant's model (the model interface of fmu/include/model.h): C twin of plant/mujoco_plant.py, with the
 * MuJoCo model built as plant/model.py builds it.
 *
 * The MJCF is resources/redbot.xml (the same file the Python plant reads); the variant's elements are deleted
 * (tables in the generated variants.h, written from plant/model.py at build time), the torso is held at
 * boom_pitch_rad for the boom root, the physics step is set, then the spec is compiled. The servo model is servo.c.
 * Each physics step is servo_step -> ctrl and actuator power -> mj_step. Bad values are refused before they reach
 * the model, each with a logged reason; start values and ranges come from the generated limits.h (the variable
 * table of fmu/plant/build.py), value references from vr.h.
 *
 * Held inputs (command_mode 0): a pulse input is a held signal. A servo gets a new pulse at a doStep only when its
 * input changed (or after initialization, or after force_safe ends), so its timeout counts from the last change of
 * its input and a step of any length gives the motion of short steps with the same held inputs; timeout_s = 0
 * (the start value) turns the timeout off.
 */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "limits.h"   /* generated at build time from the variable table (fmu/plant/build.py) */
#include "model.h"
#include "servo.h"
#include "variants.h" /* generated at build time from plant/model.py (fmu/plant/build.py) */
#include "vr.h"       /* includes robot.h, generated from common/robot.py */

#define STEPS_MAX 9007199254740992LL /* 2^53: step counts and step times stay exact in a double */

/* What an FMU state carries besides MuJoCo's and the servos' state: plain values, no pointers. */
typedef struct {
    /* parameters */
    double physics_dt_s, max_step_s;
    int root;               /* 0 boom, 1 planar */
    int ankles_driven;
    ServoParams sp;         /* timeout_s as set: 0 = off */
    ServoCal cal[N_SERVO_VARS];
    int command_mode;       /* 0 held, 1 counted */
    /* inputs */
    double pulse_us[N_SERVO_VARS];
    int enabled[N_SERVO_VARS];
    int command_seq, last_seq, force_safe;
    long long inputs_rejected;
    /* held mode: the inputs the servos got last; resend: give every servo its input at the next doStep */
    double sent_pulse_us[N_SERVO_VARS];
    int sent_enabled[N_SERVO_VARS];
    int resend;
    /* time keeping: physics steps since initialization (<= STEPS_MAX) */
    long long steps;
    double start_time_s;
    /* model-derived */
    double x0_m;
    int bad_qacc_seen;
    double out_height_m, out_pitch_rad, out_x_m; /* outputs after the last step (MuJoCo's kinematics of it) */
    int out_contact[2];
} PlantVars;

struct Model {
    PlantVars v;
    char resource_dir[4096];
    mjModel *m;
    mjData *d;
    ServoArray *servos;
    int n_servo;
    int slot_of[N_SERVO_VARS];  /* model servo i -> variable slot */
    int servo_of[N_SERVO_VARS]; /* variable slot -> model servo index or -1 */
    int act[N_SERVO_VARS], qadr[N_SERVO_VARS], dadr[N_SERVO_VARS], bit[N_SERVO_VARS];
    int torso, hip_site, floor_geom, feet[2];
    const ModelLogger *log;
};

static const char *const SLOT_NAMES[N_SERVO_VARS] = {ROBOT_SERVO_NAMES};

#define ERR(c, ...) model_error((c)->log, __VA_ARGS__)
#define START(vr) (PV_START[(vr)])

static void set_defaults(Model *c) {
    PlantVars *v = &c->v;
    memset(v, 0, sizeof *v);
    v->physics_dt_s = START(VR_PHYSICS_DT_S);
    v->max_step_s = START(VR_MAX_STEP_S);
    v->root = (int)START(VR_ROOT);
    v->ankles_driven = START(VR_ANKLES_DRIVEN) != 0.0;
    v->sp = (ServoParams){.pwm_hz = START(VR_PWM_HZ), .speed_rad_s = START(VR_SPEED_RAD_S),
                          .deadband_us = START(VR_DEADBAND_US), .delay_s = START(VR_DELAY_S),
                          .timeout_s = START(VR_TIMEOUT_S), .safe_state = (int)START(VR_SAFE_STATE),
                          .queue_len = (int)START(VR_QUEUE_LEN)};
    for (int i = 0; i < N_SERVO_VARS; i++) {
        v->cal[i] = (ServoCal){.centre_us = START(VR_CENTRE_US + i), .us_per_deg = START(VR_US_PER_DEG + i),
                               .sign = START(VR_REVERSED + i) != 0.0 ? -1.0 : 1.0, .min_us = START(VR_MIN_US + i),
                               .max_us = START(VR_MAX_US + i)};
        v->pulse_us[i] = START(VR_PULSE_US + i);
        v->enabled[i] = START(VR_ENABLED + i) != 0.0;
    }
    v->command_mode = (int)START(VR_COMMAND_MODE);
    v->command_seq = v->last_seq = (int)START(VR_COMMAND_SEQ);
    v->force_safe = (int)START(VR_FORCE_SAFE);
}

static void free_model(Model *c) {
    if (c->d) mj_deleteData(c->d);
    if (c->m) mj_deleteModel(c->m);
    free(c->servos);
    c->d = NULL;
    c->m = NULL;
    c->servos = NULL;
}

Model *model_create(const char *resource_dir, const ModelLogger *log) {
    if (resource_dir == NULL) {
        model_error(log, "the resource location is not a local directory (FMI 2: it must be a file: URI)");
        return NULL;
    }
    Model *c = calloc(1, sizeof(Model));
    if (c == NULL) {
        model_error(log, "out of memory");
        return NULL;
    }
    c->log = log;
    snprintf(c->resource_dir, sizeof c->resource_dir, "%s", resource_dir);
    set_defaults(c);
    return c;
}

void model_free(Model *c) {
    if (c == NULL) return;
    free_model(c);
    free(c);
}

ModelStatus model_reset(Model *c) {
    free_model(c);
    set_defaults(c);
    return MODEL_OK;
}

static int loaded(const Model *c) { return c->m != NULL; }

/* The servo model's parameters: timeout_s = 0 (off) becomes a timeout no step reaches. A servo that never had a
 * pulse, or was forced to its safe state, stays there (its last pulse is at -infinity). */
static ServoParams servo_params(const PlantVars *v) {
    ServoParams p = v->sp;
    if (p.timeout_s == 0.0) p.timeout_s = DBL_MAX;
    return p;
}

static void gather_measured(const Model *c, double *q) {
    for (int i = 0; i < c->n_servo; i++) q[i] = c->d->qpos[c->qadr[i]];
}

/* An unpowered (limp) servo's actuator group is disabled: no torque at all. */
static void apply_power_and_ctrl(Model *c) {
    int mask = 0;
    for (int i = 0; i < c->n_servo; i++) {
        c->d->ctrl[c->act[i]] = c->servos->setpoint_rad[i];
        if (c->servos->status[i] == SERVO_LIMP) mask |= c->bit[i];
    }
    c->m->opt.disableactuator = mask;
}

static int contact(const Model *c, int foot) {
    for (int i = 0; i < c->d->ncon; i++) {
        const int *g = c->d->contact[i].geom;
        if ((g[0] == c->floor_geom && g[1] == c->feet[foot]) || (g[1] == c->floor_geom && g[0] == c->feet[foot])) return 1;
    }
    return 0;
}

/* The outputs MuJoCo's kinematics give after a step, kept so an FMU state restores them exactly. */
static void update_outputs(Model *c) {
    PlantVars *v = &c->v;
    const double *r = c->d->xmat + 9 * c->torso; /* row-major 3x3 */
    v->out_height_m = c->d->site_xpos[3 * c->hip_site + 2];
    v->out_pitch_rad = atan2(r[2], r[8]);
    v->out_x_m = c->d->site_xpos[3 * c->hip_site + 0] - v->x0_m;
    v->out_contact[0] = contact(c, 0);
    v->out_contact[1] = contact(c, 1);
}

static ModelStatus delete_elements(Model *c, mjSpec *spec, const VariantDeletion *table, int n, const char *path) {
    for (int i = 0; i < n; i++) {
        mjsElement *e = mjs_findElement(spec, table[i].type, table[i].name);
        if (e == NULL)
            return ERR(c, "MJCF '%s' has no %s named '%s' (needed by root %s, ankles_driven %d)", path,
                       table[i].kind, table[i].name, c->v.root ? "planar" : "boom", c->v.ankles_driven);
        if (mjs_delete(spec, e) != 0) return ERR(c, "MJCF '%s': cannot delete %s '%s'", path, table[i].kind, table[i].name);
    }
    return MODEL_OK;
}

static ModelStatus find_id(Model *c, mjtObj type, const char *kind, const char *name, const char *path, int *out) {
    *out = mj_name2id(c->m, type, name);
    if (*out < 0) return ERR(c, "MJCF '%s' has no %s named '%s'", path, kind, name);
    return MODEL_OK;
}

/* Build the model and servos from the parameters and reset to the start time. */
static ModelStatus load(Model *c) {
    char path[4200], err[1024] = "";
    char reason[512];
    PlantVars *v = &c->v;
    free_model(c);
    if (c->resource_dir[0] == '\0') return ERR(c, "no resource location given: the FMU needs resources/%s", MODEL_RESOURCE);
    int n = v->ankles_driven ? N_SERVO_VARS : ROBOT_N_FIVE_LINK;
    ServoParams checked = v->sp;
    if (checked.timeout_s == 0.0) checked.timeout_s = PV_MAX[VR_TIMEOUT_S]; /* off: servo_check knows (0, 60] */
    if (!servo_check(&checked, v->cal, n, reason, sizeof reason)) return ERR(c, "%s", reason);
    size_t len = strlen(c->resource_dir);
    snprintf(path, sizeof path, "%s%s%s", c->resource_dir, (len && c->resource_dir[len - 1] == '/') ? "" : "/", MODEL_RESOURCE);
    FILE *f = fopen(path, "rb");
    if (f == NULL) return ERR(c, "cannot read MJCF '%s' (missing resources?)", path);
    fclose(f);
    mjSpec *spec = mj_parseXML(path, NULL, err, (int)sizeof err);
    if (spec == NULL) return ERR(c, "cannot load MJCF '%s': %s", path, err);
    ModelStatus rc = MODEL_OK;
    if (v->root == 0) rc = delete_elements(c, spec, DELETE_FOR_BOOM, N_DELETE_FOR_BOOM, path);
    else rc = delete_elements(c, spec, DELETE_FOR_PLANAR, N_DELETE_FOR_PLANAR, path);
    if (rc == MODEL_OK && !v->ankles_driven)
        rc = delete_elements(c, spec, DELETE_FOR_LOCKED_ANKLES, N_DELETE_FOR_LOCKED_ANKLES, path);
    if (rc == MODEL_OK && v->root == 0) {
        mjsElement *e = mjs_findElement(spec, mjOBJ_NUMERIC, BOOM_PITCH_NUMERIC);
        mjsNumeric *num = e ? mjs_asNumeric(e) : NULL;
        int size = 0;
        const double *data = num ? mjs_getDouble(num->data, &size) : NULL;
        mjsBody *torso = mjs_findBody(spec, TORSO_BODY);
        if (data == NULL || size != 1 || !isfinite(data[0])) {
            rc = ERR(c, "MJCF '%s' needs <custom><numeric name='%s' data='<one finite number>'/></custom>", path, BOOM_PITCH_NUMERIC);
        } else if (torso == NULL) {
            rc = ERR(c, "MJCF '%s' has no body named '%s'", path, TORSO_BODY);
        } else {
            double p = data[0];
            torso->quat[0] = cos(p / 2);
            torso->quat[1] = 0.0;
            torso->quat[2] = sin(p / 2);
            torso->quat[3] = 0.0;
        }
    }
    if (rc == MODEL_OK) {
        spec->option.timestep = v->physics_dt_s;
        c->m = mj_compile(spec, NULL);
        if (c->m == NULL) rc = ERR(c, "cannot compile MJCF '%s': %s", path, mjs_getError(spec));
    }
    mj_deleteSpec(spec);
    if (rc != MODEL_OK) return rc;
    c->d = mj_makeData(c->m);
    c->servos = calloc(1, sizeof(ServoArray));
    if (c->d == NULL || c->servos == NULL) {
        free_model(c);
        return ERR(c, "out of memory building the model");
    }
    /* model servos in slot order (common/robot.py SERVOS), each with its actuator and joint */
    const char *cat = "actuator";
    c->n_servo = n;
    for (int j = 0; j < N_SERVO_VARS; j++) c->servo_of[j] = -1;
    ServoCal cal[N_SERVO_VARS];
    for (int i = 0; i < n; i++) {
        int a, jnt;
        if (find_id(c, mjOBJ_ACTUATOR, cat, SLOT_NAMES[i], path, &a) != MODEL_OK ||
            find_id(c, mjOBJ_JOINT, "joint", SLOT_NAMES[i], path, &jnt) != MODEL_OK) {
            free_model(c);
            return MODEL_ERROR;
        }
        c->slot_of[i] = i;
        c->servo_of[i] = i;
        c->act[i] = a;
        c->qadr[i] = c->m->jnt_qposadr[jnt];
        c->dadr[i] = c->m->jnt_dofadr[jnt];
        c->bit[i] = 1 << c->m->actuator_group[a];
        cal[i] = v->cal[i];
    }
    if (find_id(c, mjOBJ_BODY, "body", TORSO_BODY, path, &c->torso) != MODEL_OK ||
        find_id(c, mjOBJ_SITE, "site", HIP_SITE, path, &c->hip_site) != MODEL_OK ||
        find_id(c, mjOBJ_GEOM, "geom", FLOOR_GEOM, path, &c->floor_geom) != MODEL_OK ||
        find_id(c, mjOBJ_GEOM, "geom", FOOT_GEOMS[0], path, &c->feet[0]) != MODEL_OK ||
        find_id(c, mjOBJ_GEOM, "geom", FOOT_GEOMS[1], path, &c->feet[1]) != MODEL_OK) {
        free_model(c);
        return MODEL_ERROR;
    }
    /* the Python plant's reset(): initial pose, forward kinematics, servos without pulse */
    mj_resetData(c->m, c->d);
    mj_forward(c->m, c->d);
    v->steps = 0;
    v->x0_m = c->d->site_xpos[3 * c->hip_site + 0];
    double q[N_SERVO_VARS];
    gather_measured(c, q);
    ServoParams sp = servo_params(v);
    servo_init(c->servos, &sp, cal, n, q);
    apply_power_and_ctrl(c);
    v->last_seq = v->command_seq;
    v->resend = 1;
    v->bad_qacc_seen = 0;
    update_outputs(c);
    model_log(c->log, MODEL_OK, "logEvents", "model '%s' loaded: root %s, %d servos, physics step %g s", path,
              v->root ? "planar" : "boom", n, v->physics_dt_s);
    return MODEL_OK;
}

static double plant_time(const Model *c) { return (double)c->v.steps * c->v.physics_dt_s; }

/* A command at the start of a step. Held mode: each servo whose input changed gets its pulse (all of them after
 * initialization or a force_safe), unless force_safe is set. Counted mode: every servo, when command_seq changed. */
static void apply_inputs(Model *c, double t) {
    PlantVars *v = &c->v;
    ServoArray *s = c->servos;
    double pulses[N_SERVO_VARS];
    unsigned char send[N_SERVO_VARS];
    int any = 0;
    if (v->force_safe) {
        servo_force_safe(s, v->force_safe == 2);
        v->resend = 1;
    }
    int counted = v->command_mode == 1 && v->command_seq != v->last_seq;
    v->last_seq = v->command_seq;
    if (v->command_mode == 0 && v->force_safe) return;
    if (v->command_mode == 1 && !counted) return;
    for (int i = 0; i < c->n_servo; i++) {
        int j = c->slot_of[i], en = v->enabled[j] != 0;
        pulses[i] = v->pulse_us[j];
        if (v->command_mode == 1) send[i] = (unsigned char)en;
        else send[i] = (unsigned char)(en && (v->resend || !v->sent_enabled[j] || pulses[i] != v->sent_pulse_us[j]));
        v->sent_pulse_us[j] = pulses[i];
        v->sent_enabled[j] = en;
        any |= send[i];
    }
    v->resend = 0;
    if (any) servo_apply(s, pulses, send, t, NULL);
}

/* A servo in its safe state after a timeout (it had a pulse, was not forced there). */
static int timed_out(const ServoArray *s, int i) {
    return s->status[i] != SERVO_ACTIVE && !s->forced_limp[i] && isfinite(s->last_pulse_s[i]);
}

ModelStatus model_do_step(Model *c, double t_s, double h_s) {
    PlantVars *v = &c->v;
    if (!loaded(c)) return ERR(c, "doStep: the model is not loaded (initialization failed or not done)");
    double dt = v->physics_dt_s;
    if (!isfinite(h_s) || !(h_s > 0.0))
        return ERR(c, "communicationStepSize = %.17g s: must be a positive whole multiple of the physics step %g s", h_s, dt);
    if (h_s > v->max_step_s)
        return ERR(c, "communicationStepSize = %.17g s is longer than max_step_s = %g s (a parameter)", h_s, v->max_step_s);
    double ratio = h_s / dt;
    if (!(ratio <= (double)(STEPS_MAX - v->steps)))
        return ERR(c, "doStep: %.17g s takes %.17g physics steps of %g s: past the 2^53 steps this FMU counts exactly",
                   h_s, ratio, dt);
    double k = nearbyint(ratio);
    if (!(k >= 1.0) || fabs(ratio - k) > 1e-6)
        return ERR(c, "communicationStepSize = %.17g s: must be a positive whole multiple of the physics step %g s", h_s, dt);
    long long n = (long long)k;
    double now = v->start_time_s + plant_time(c);
    /* a master that skips or repeats a step is off by >= one physics step; float drift of a summed time is far less */
    if (!isfinite(t_s) || fabs(t_s - now) > 0.01 * dt)
        return ERR(c, "currentCommunicationPoint = %.17g s, but the FMU is at %.17g s", t_s, now);
    ServoArray *s = c->servos;
    apply_inputs(c, plant_time(c));
    long long timeouts[N_SERVO_VARS];
    for (int i = 0; i < c->n_servo; i++) timeouts[i] = s->timeouts[i];
    double q[N_SERVO_VARS];
    for (long long j = 0; j < n; j++) {
        gather_measured(c, q);
        servo_step(s, dt, (double)v->steps * dt, q);
        apply_power_and_ctrl(c);
        mj_step(c->m, c->d);
        v->steps++;
    }
    update_outputs(c);
    for (int i = 0; i < c->n_servo; i++)
        if (s->timeouts[i] > timeouts[i] && timed_out(s, i))
            model_log(c->log, MODEL_WARNING, "logStatusWarning",
                      "%s: no new pulse for timeout_s = %g s (%s since t = %.6g s): %s, in the step from t = %.6g s",
                      SLOT_NAMES[c->slot_of[i]], v->sp.timeout_s,
                      v->command_mode == 0 ? "input unchanged" : "no command", v->start_time_s + s->last_pulse_s[i],
                      s->status[i] == SERVO_LIMP ? "limp" : "holding", now);
    int bad = c->d->warning[mjWARN_BADQACC].number;
    if (bad > v->bad_qacc_seen) {
        v->bad_qacc_seen = bad;
        model_log(c->log, MODEL_WARNING, "logStatusWarning", "MuJoCo reset the simulation after an unstable step (bad qacc) at t = %g s", now);
        return MODEL_WARNING;
    }
    return MODEL_OK;
}

ModelStatus model_enter_initialization(Model *c, double start_time_s) {
    c->v.start_time_s = start_time_s;
    return MODEL_OK;
}

ModelStatus model_exit_initialization(Model *c) { return loaded(c) ? MODEL_OK : load(c); }

/* Outputs asked for during initialization: build the model now (rebuilt if a parameter changes afterwards). */
void model_update_initial_outputs(Model *c) {
    if (!loaded(c)) load(c);
}

double model_time(const Model *c) { return c->v.start_time_s + (loaded(c) ? plant_time(c) : 0.0); }

/* ---------------------------------------------------------------- variables */

#define IN_SLOT(vr, base) ((vr) >= (base) && (vr) < (base) + N_SERVO_VARS)

static ModelStatus need_model(Model *c, ValueReference vr) {
    if (loaded(c)) return MODEL_OK;
    return ERR(c, "value reference %u: outputs are available once the model is initialized", vr);
}

static int is_real_param(ValueReference vr) {
    return IN_SLOT(vr, VR_CENTRE_US) || IN_SLOT(vr, VR_US_PER_DEG) || IN_SLOT(vr, VR_MIN_US) || IN_SLOT(vr, VR_MAX_US) ||
           vr == VR_PHYSICS_DT_S || vr == VR_PWM_HZ || vr == VR_SPEED_RAD_S || vr == VR_DEADBAND_US ||
           vr == VR_DELAY_S || vr == VR_TIMEOUT_S || vr == VR_MAX_STEP_S;
}

/* Tunable parameters may change between steps; the servo model takes the new value at once. */
static int is_tunable(ValueReference vr) {
    return vr == VR_SPEED_RAD_S || vr == VR_DEADBAND_US || vr == VR_DELAY_S || vr == VR_TIMEOUT_S ||
           vr == VR_SAFE_STATE || vr == VR_MAX_STEP_S;
}

ModelStatus model_get_float64(Model *c, ValueReference vr, double *out) {
    const PlantVars *v = &c->v;
    if (vr == VR_TIME) { *out = model_time(c); return MODEL_OK; }
    if (IN_SLOT(vr, VR_PULSE_US)) { *out = v->pulse_us[vr - VR_PULSE_US]; return MODEL_OK; }
    if (IN_SLOT(vr, VR_CENTRE_US)) { *out = v->cal[vr - VR_CENTRE_US].centre_us; return MODEL_OK; }
    if (IN_SLOT(vr, VR_US_PER_DEG)) { *out = v->cal[vr - VR_US_PER_DEG].us_per_deg; return MODEL_OK; }
    if (IN_SLOT(vr, VR_MIN_US)) { *out = v->cal[vr - VR_MIN_US].min_us; return MODEL_OK; }
    if (IN_SLOT(vr, VR_MAX_US)) { *out = v->cal[vr - VR_MAX_US].max_us; return MODEL_OK; }
    switch (vr) {
    case VR_PHYSICS_DT_S: *out = v->physics_dt_s; return MODEL_OK;
    case VR_MAX_STEP_S: *out = v->max_step_s; return MODEL_OK;
    case VR_PWM_HZ: *out = v->sp.pwm_hz; return MODEL_OK;
    case VR_SPEED_RAD_S: *out = v->sp.speed_rad_s; return MODEL_OK;
    case VR_DEADBAND_US: *out = v->sp.deadband_us; return MODEL_OK;
    case VR_DELAY_S: *out = v->sp.delay_s; return MODEL_OK;
    case VR_TIMEOUT_S: *out = v->sp.timeout_s; return MODEL_OK;
    default: break;
    }
    int is_output = IN_SLOT(vr, VR_ANGLE_RAD) || IN_SLOT(vr, VR_VELOCITY_RAD_S) || vr == VR_TORSO_HEIGHT_M ||
                    vr == VR_TORSO_PITCH_RAD || vr == VR_X_M;
    if (!is_output) return ERR(c, "getReal/getFloat64: unknown value reference %u", vr);
    if (need_model(c, vr) != MODEL_OK) return MODEL_ERROR;
    if (IN_SLOT(vr, VR_ANGLE_RAD)) {
        int i = c->servo_of[vr - VR_ANGLE_RAD];
        *out = i < 0 ? 0.0 : c->d->qpos[c->qadr[i]];
    } else if (IN_SLOT(vr, VR_VELOCITY_RAD_S)) {
        int i = c->servo_of[vr - VR_VELOCITY_RAD_S];
        *out = i < 0 ? 0.0 : c->d->qvel[c->dadr[i]];
    } else if (vr == VR_TORSO_HEIGHT_M) {
        *out = v->out_height_m;
    } else if (vr == VR_TORSO_PITCH_RAD) {
        *out = v->out_pitch_rad;
    } else {
        *out = v->out_x_m;
    }
    return MODEL_OK;
}

/* The value checks every setter makes, in order: the phase (fixed parameters only until initialization ends), then
 * the declared range (finite, within [min, max] of limits.h); a refusal is counted in inputs_rejected. */
static ModelStatus check_value(Model *c, ValueReference vr, double x, ModelPhase phase) {
    if (phase != PHASE_INSTANTIATED && phase != PHASE_INITIALIZATION && !is_tunable(vr) &&
        vr >= VR_PHYSICS_DT_S)
        return ERR(c, "%s (value reference %u) is a fixed parameter: it can only be set before the end of "
                   "initialization", PV_NAME[vr], vr);
    if (!(x >= PV_MIN[vr] && x <= PV_MAX[vr])) {
        c->v.inputs_rejected++;
        return ERR(c, "%s = %.17g rejected (nothing stored): must be finite and in [%.17g, %.17g]", PV_NAME[vr], x,
                   PV_MIN[vr], PV_MAX[vr]);
    }
    return MODEL_OK;
}

/* A fixed parameter changed during initialization after the model was built early: rebuild at exitInit. A tunable
 * one reaches the servo model directly. */
static void params_changed(Model *c, ValueReference vr) {
    if (is_tunable(vr)) {
        if (loaded(c)) c->servos->p = servo_params(&c->v);
    } else if (loaded(c)) {
        free_model(c);
    }
}

ModelStatus model_set_float64(Model *c, ValueReference vr, double x, ModelPhase phase, bool store) {
    PlantVars *v = &c->v;
    if (!IN_SLOT(vr, VR_PULSE_US) && !is_real_param(vr))
        return ERR(c, "setReal/setFloat64: value reference %u is not a Real input or parameter", vr);
    if (check_value(c, vr, x, phase) != MODEL_OK) return MODEL_ERROR;
    if (!store) return MODEL_OK;
    if (IN_SLOT(vr, VR_PULSE_US)) {
        v->pulse_us[vr - VR_PULSE_US] = x;
        return MODEL_OK;
    }
    if (IN_SLOT(vr, VR_CENTRE_US)) v->cal[vr - VR_CENTRE_US].centre_us = x;
    else if (IN_SLOT(vr, VR_US_PER_DEG)) v->cal[vr - VR_US_PER_DEG].us_per_deg = x;
    else if (IN_SLOT(vr, VR_MIN_US)) v->cal[vr - VR_MIN_US].min_us = x;
    else if (IN_SLOT(vr, VR_MAX_US)) v->cal[vr - VR_MAX_US].max_us = x;
    else if (vr == VR_PHYSICS_DT_S) v->physics_dt_s = x;
    else if (vr == VR_MAX_STEP_S) v->max_step_s = x;
    else if (vr == VR_PWM_HZ) v->sp.pwm_hz = x;
    else if (vr == VR_SPEED_RAD_S) v->sp.speed_rad_s = x;
    else if (vr == VR_DEADBAND_US) v->sp.deadband_us = x;
    else if (vr == VR_DELAY_S) v->sp.delay_s = x;
    else v->sp.timeout_s = x;
    params_changed(c, vr);
    return MODEL_OK;
}

static int clamp_count(long long n) { return (int)(n > 2147483647LL ? 2147483647LL : n); }

ModelStatus model_get_int32(Model *c, ValueReference vr, int32_t *out) {
    const PlantVars *v = &c->v;
    switch (vr) {
    case VR_COMMAND_SEQ: *out = v->command_seq; return MODEL_OK;
    case VR_FORCE_SAFE: *out = v->force_safe; return MODEL_OK;
    case VR_ROOT: *out = v->root; return MODEL_OK;
    case VR_SAFE_STATE: *out = v->sp.safe_state; return MODEL_OK;
    case VR_QUEUE_LEN: *out = v->sp.queue_len; return MODEL_OK;
    case VR_COMMAND_MODE: *out = v->command_mode; return MODEL_OK;
    case VR_INPUTS_REJECTED: *out = clamp_count(v->inputs_rejected); return MODEL_OK;
    default: break;
    }
    if (!IN_SLOT(vr, VR_STATUS) && vr != VR_PULSES_REJECTED && vr != VR_SERVOS_TIMED_OUT)
        return ERR(c, "getInteger/getInt32: unknown value reference %u", vr);
    if (need_model(c, vr) != MODEL_OK) return MODEL_ERROR;
    if (vr == VR_PULSES_REJECTED) {
        *out = clamp_count(servo_rejected_total(c->servos));
    } else if (vr == VR_SERVOS_TIMED_OUT) {
        int k = 0;
        for (int i = 0; i < c->n_servo; i++) k += timed_out(c->servos, i);
        *out = k;
    } else {
        int i = c->servo_of[vr - VR_STATUS];
        *out = i < 0 ? SERVO_LIMP : c->servos->status[i];
    }
    return MODEL_OK;
}

ModelStatus model_set_int32(Model *c, ValueReference vr, int32_t x, ModelPhase phase, bool store) {
    PlantVars *v = &c->v;
    if (vr != VR_COMMAND_SEQ && vr != VR_FORCE_SAFE && vr != VR_ROOT && vr != VR_SAFE_STATE && vr != VR_QUEUE_LEN &&
        vr != VR_COMMAND_MODE)
        return ERR(c, "setInteger/setInt32: value reference %u is not an Integer input or parameter", vr);
    if (check_value(c, vr, (double)x, phase) != MODEL_OK) return MODEL_ERROR;
    if (!store) return MODEL_OK;
    if (vr == VR_COMMAND_SEQ) { v->command_seq = x; return MODEL_OK; }
    if (vr == VR_FORCE_SAFE) { v->force_safe = x; return MODEL_OK; }
    if (vr == VR_ROOT) v->root = x;
    else if (vr == VR_SAFE_STATE) v->sp.safe_state = x;
    else if (vr == VR_QUEUE_LEN) v->sp.queue_len = x;
    else v->command_mode = x;
    params_changed(c, vr);
    return MODEL_OK;
}

ModelStatus model_get_boolean(Model *c, ValueReference vr, bool *out) {
    const PlantVars *v = &c->v;
    if (IN_SLOT(vr, VR_ENABLED)) { *out = v->enabled[vr - VR_ENABLED]; return MODEL_OK; }
    if (IN_SLOT(vr, VR_REVERSED)) { *out = v->cal[vr - VR_REVERSED].sign < 0.0; return MODEL_OK; }
    if (vr == VR_ANKLES_DRIVEN) { *out = v->ankles_driven; return MODEL_OK; }
    if (vr != VR_CONTACT_LEFT && vr != VR_CONTACT_RIGHT) return ERR(c, "getBoolean: unknown value reference %u", vr);
    if (need_model(c, vr) != MODEL_OK) return MODEL_ERROR;
    *out = v->out_contact[vr == VR_CONTACT_LEFT ? 0 : 1];
    return MODEL_OK;
}

ModelStatus model_set_boolean(Model *c, ValueReference vr, bool x, ModelPhase phase, bool store) {
    PlantVars *v = &c->v;
    if (!IN_SLOT(vr, VR_ENABLED) && !IN_SLOT(vr, VR_REVERSED) && vr != VR_ANKLES_DRIVEN)
        return ERR(c, "setBoolean: value reference %u is not a Boolean input or parameter", vr);
    if (check_value(c, vr, x ? 1.0 : 0.0, phase) != MODEL_OK) return MODEL_ERROR;
    if (!store) return MODEL_OK;
    if (IN_SLOT(vr, VR_ENABLED)) { v->enabled[vr - VR_ENABLED] = x; return MODEL_OK; }
    if (IN_SLOT(vr, VR_REVERSED)) v->cal[vr - VR_REVERSED].sign = x ? -1.0 : 1.0;
    else v->ankles_driven = x;
    params_changed(c, vr);
    return MODEL_OK;
}

/* ---------------------------------------------------------------- FMU state
 *
 * The bytes: int32 loaded, PlantVars; when loaded also the ServoArray, the actuator power mask, MuJoCo's warning
 * counters, int32 n and MuJoCo's full integration state (mj_getState, mjSTATE_INTEGRATION: time, qpos, qvel, act,
 * warm start, controls, applied forces, ...; n doubles). The outputs kept in PlantVars come back as they were, the
 * model is rebuilt when the state's physics step, root or ankles differ from the loaded one. */

#define STATE_SIG mjSTATE_INTEGRATION

typedef struct {
    int32_t loaded;
    PlantVars v;
} StateHead;

typedef struct {
    ServoArray servos;
    int32_t disableactuator;
    mjWarningStat warning[mjNWARNING];
    int32_t n;
} StatePhysics;

size_t model_state_size(const Model *c) {
    size_t n = sizeof(StateHead);
    if (loaded(c)) n += sizeof(StatePhysics) + sizeof(mjtNum) * (size_t)mj_stateSize(c->m, STATE_SIG);
    return n;
}

void model_state_write(const Model *c, unsigned char *out) {
    StateHead h;
    memset(&h, 0, sizeof h);
    h.loaded = loaded(c);
    memcpy(&h.v, &c->v, sizeof h.v);
    memcpy(out, &h, sizeof h);
    if (!h.loaded) return;
    StatePhysics *p = calloc(1, sizeof *p);  /* ~65 kB: off the stack */
    if (p == NULL) return;                   /* unreachable in practice; the checksum still covers what is there */
    memcpy(&p->servos, c->servos, sizeof p->servos);
    p->disableactuator = c->m->opt.disableactuator;
    memcpy(p->warning, c->d->warning, sizeof p->warning);
    p->n = mj_stateSize(c->m, STATE_SIG);
    memcpy(out + sizeof h, p, sizeof *p);
    mj_getState(c->m, c->d, (mjtNum *)(void *)(out + sizeof h + sizeof *p), STATE_SIG);
    free(p);
}

ModelStatus model_state_read(Model *c, const unsigned char *in, size_t n) {
    StateHead h;
    if (n < sizeof h) return ERR(c, "setFMUstate: the state's model part has %zu bytes, fewer than its header", n);
    memcpy(&h, in, sizeof h);
    if (!h.loaded) {
        if (n != sizeof h) return ERR(c, "setFMUstate: the state's model part has %zu bytes, expected %zu", n, sizeof h);
        free_model(c);
        memcpy(&c->v, &h.v, sizeof c->v);
        return MODEL_OK;
    }
    if (n < sizeof h + sizeof(StatePhysics))
        return ERR(c, "setFMUstate: the state's model part has %zu bytes, too few for its physics", n);
    int same = loaded(c) && h.v.physics_dt_s == c->v.physics_dt_s && h.v.root == c->v.root &&
               h.v.ankles_driven == c->v.ankles_driven;
    memcpy(&c->v, &h.v, sizeof c->v);
    if (!same && load(c) != MODEL_OK) return ERR(c, "setFMUstate: cannot rebuild the state's model (see above)");
    StatePhysics *p = malloc(sizeof *p);
    if (p == NULL) return ERR(c, "setFMUstate: out of memory");
    memcpy(p, in + sizeof h, sizeof *p);
    int have = mj_stateSize(c->m, STATE_SIG), got = p->n;
    size_t want = sizeof h + sizeof *p + sizeof(mjtNum) * (size_t)have;
    if (got != have || n != want || p->servos.n != c->n_servo) {
        free(p);
        return ERR(c, "setFMUstate: the state's physics (%d values, %zu bytes) is not of this model (%d values, %zu "
                   "bytes)", got, n, have, want);
    }
    memcpy(&c->v, &h.v, sizeof c->v); /* load() reset the counters */
    memcpy(c->servos, &p->servos, sizeof p->servos);
    c->m->opt.disableactuator = p->disableactuator;
    memcpy(c->d->warning, p->warning, sizeof p->warning);
    free(p);
    mj_setState(c->m, c->d, (const mjtNum *)(const void *)(in + sizeof h + sizeof(StatePhysics)), STATE_SIG);
    return MODEL_OK;
}
