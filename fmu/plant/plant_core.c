/* RedBotPlant's model (the model interface of fmu/include/model.h): C twin of plant/mujoco_plant.py, with the
 * MuJoCo model built as plant/model.py builds it.
 *
 * The MJCF is resources/redbot.xml (the same file the Python plant reads); the variant's elements are deleted
 * (tables in the generated variants.h, written from plant/model.py at build time), the torso is held at
 * boom_pitch_rad for the boom root, the physics step is set, then the spec is compiled. The servo model is servo.c.
 * Each physics step is servo_step -> ctrl and actuator power -> mj_step. Bad values are refused before they reach
 * the model, each with a logged reason. Value references: vr.h.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "model.h"
#include "servo.h"
#include "variants.h" /* generated at build time from plant/model.py (fmu/plant/build.py) */
#include "vr.h"       /* includes robot.h, generated from common/robot.py */

struct Model {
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
    const ModelLogger *log;
};

static const char *const SLOT_NAMES[N_SERVO_VARS] = {ROBOT_SERVO_NAMES};

#define ERR(c, ...) model_error((c)->log, __VA_ARGS__)

static void set_defaults(Model *c) {
    c->physics_dt_s = 0.001;
    c->root = 0;
    c->ankles_driven = 0;
    c->sp = (ServoParams){.pwm_hz = ROBOT_DEFAULT_PWM_HZ, .speed_rad_s = 6.2, .deadband_us = 4.0, .delay_s = 0.001,
                          .timeout_s = 0.06, .safe_state = SERVO_LIMP, .queue_len = 16};
    for (int i = 0; i < N_SERVO_VARS; i++) {
        c->cal[i] = SERVO_CAL_DEFAULT;
        c->pulse_us[i] = ROBOT_DEFAULT_CENTRE_US;
        c->enabled[i] = 1;
    }
    c->command_mode = 0;
    c->command_seq = c->last_seq = 0;
    c->force_safe = 0;
    c->inputs_rejected = 0;
    c->start_time_s = 0.0;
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

static ModelStatus delete_elements(Model *c, mjSpec *spec, const VariantDeletion *table, int n, const char *path) {
    for (int i = 0; i < n; i++) {
        mjsElement *e = mjs_findElement(spec, table[i].type, table[i].name);
        if (e == NULL)
            return ERR(c, "MJCF '%s' has no %s named '%s' (needed by root %s, ankles_driven %d)", path,
                       table[i].kind, table[i].name, c->root ? "planar" : "boom", c->ankles_driven);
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
    free_model(c);
    if (c->resource_dir[0] == '\0') return ERR(c, "no resource location given: the FMU needs resources/%s", MODEL_RESOURCE);
    if (!(c->physics_dt_s > 0.0 && c->physics_dt_s <= 0.01))
        return ERR(c, "physics_dt_s = %g: must be in (0, 0.01]", c->physics_dt_s);
    if (c->root != 0 && c->root != 1) return ERR(c, "root = %d: allowed 0 (boom), 1 (planar)", c->root);
    int n = c->ankles_driven ? N_SERVO_VARS : ROBOT_N_FIVE_LINK;
    if (!servo_check(&c->sp, c->cal, n, reason, sizeof reason)) return ERR(c, "%s", reason);
    size_t len = strlen(c->resource_dir);
    snprintf(path, sizeof path, "%s%s%s", c->resource_dir, (len && c->resource_dir[len - 1] == '/') ? "" : "/", MODEL_RESOURCE);
    FILE *f = fopen(path, "rb");
    if (f == NULL) return ERR(c, "cannot read MJCF '%s' (missing resources?)", path);
    fclose(f);
    mjSpec *spec = mj_parseXML(path, NULL, err, (int)sizeof err);
    if (spec == NULL) return ERR(c, "cannot load MJCF '%s': %s", path, err);
    ModelStatus rc = MODEL_OK;
    if (c->root == 0) rc = delete_elements(c, spec, DELETE_FOR_BOOM, N_DELETE_FOR_BOOM, path);
    else rc = delete_elements(c, spec, DELETE_FOR_PLANAR, N_DELETE_FOR_PLANAR, path);
    if (rc == MODEL_OK && !c->ankles_driven)
        rc = delete_elements(c, spec, DELETE_FOR_LOCKED_ANKLES, N_DELETE_FOR_LOCKED_ANKLES, path);
    if (rc == MODEL_OK && c->root == 0) {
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
        spec->option.timestep = c->physics_dt_s;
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
        cal[i] = c->cal[i];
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
    c->steps = 0;
    c->x0_m = c->d->site_xpos[3 * c->hip_site + 0];
    double q[N_SERVO_VARS];
    gather_measured(c, q);
    servo_init(c->servos, &c->sp, cal, n, q);
    apply_power_and_ctrl(c);
    c->last_seq = c->command_seq;
    c->bad_qacc_seen = 0;
    model_log(c->log, MODEL_OK, "logEvents", "model '%s' loaded: root %s, %d servos, physics step %g s", path,
              c->root ? "planar" : "boom", n, c->physics_dt_s);
    return MODEL_OK;
}

static double plant_time(const Model *c) { return (double)c->steps * c->physics_dt_s; }

ModelStatus model_do_step(Model *c, double t_s, double h_s) {
    if (!loaded(c)) return ERR(c, "doStep: the model is not loaded (initialization failed or not done)");
    double dt = c->physics_dt_s;
    double ratio = h_s / dt;
    double k = isfinite(ratio) ? nearbyint(ratio) : 0.0;
    if (!(k >= 1.0) || fabs(ratio - k) > 1e-6)
        return ERR(c, "communicationStepSize = %.17g s: must be a positive whole multiple of the physics step %g s", h_s, dt);
    double now = c->start_time_s + plant_time(c);
    /* a master that skips or repeats a step is off by >= one physics step; float drift of a summed time is far less */
    if (!isfinite(t_s) || fabs(t_s - now) > 0.01 * dt)
        return ERR(c, "currentCommunicationPoint = %.17g s, but the FMU is at %.17g s", t_s, now);
    long long n = (long long)k;
    ServoArray *s = c->servos;
    double t = plant_time(c);
    if (c->force_safe) servo_force_safe(s, c->force_safe == 2);
    int apply = c->command_mode == 0 ? !c->force_safe : c->command_seq != c->last_seq;
    c->last_seq = c->command_seq;
    if (apply) {
        double pulses[N_SERVO_VARS];
        unsigned char enabled[N_SERVO_VARS];
        for (int i = 0; i < c->n_servo; i++) {
            pulses[i] = c->pulse_us[c->slot_of[i]];
            enabled[i] = (unsigned char)(c->enabled[c->slot_of[i]] != 0);
        }
        servo_apply(s, pulses, enabled, t, NULL);
    }
    double q[N_SERVO_VARS];
    for (long long j = 0; j < n; j++) {
        gather_measured(c, q);
        servo_step(s, dt, (double)c->steps * dt, q);
        apply_power_and_ctrl(c);
        mj_step(c->m, c->d);
        c->steps++;
    }
    int bad = c->d->warning[mjWARN_BADQACC].number;
    if (bad > c->bad_qacc_seen) {
        c->bad_qacc_seen = bad;
        model_log(c->log, MODEL_WARNING, "logStatusWarning", "MuJoCo reset the simulation after an unstable step (bad qacc) at t = %g s", now);
        return MODEL_WARNING;
    }
    return MODEL_OK;
}

ModelStatus model_enter_initialization(Model *c, double start_time_s) {
    c->start_time_s = start_time_s;
    return MODEL_OK;
}

ModelStatus model_exit_initialization(Model *c) { return loaded(c) ? MODEL_OK : load(c); }

/* Outputs asked for during initialization: build the model now (rebuilt if a parameter changes afterwards). */
void model_update_initial_outputs(Model *c) {
    if (!loaded(c)) load(c);
}

double model_time(const Model *c) { return c->start_time_s + (loaded(c) ? plant_time(c) : 0.0); }

static int contact(const Model *c, int foot) {
    for (int i = 0; i < c->d->ncon; i++) {
        const int *g = c->d->contact[i].geom;
        if ((g[0] == c->floor_geom && g[1] == c->feet[foot]) || (g[1] == c->floor_geom && g[0] == c->feet[foot])) return 1;
    }
    return 0;
}

#define IN_SLOT(vr, base) ((vr) >= (base) && (vr) < (base) + N_SERVO_VARS)

static ModelStatus need_model(Model *c, ValueReference vr) {
    if (loaded(c)) return MODEL_OK;
    return ERR(c, "value reference %u: outputs are available once the model is initialized", vr);
}

ModelStatus model_get_float64(Model *c, ValueReference vr, double *v) {
    if (vr == VR_TIME) { *v = model_time(c); return MODEL_OK; }
    if (IN_SLOT(vr, VR_PULSE_US)) { *v = c->pulse_us[vr - VR_PULSE_US]; return MODEL_OK; }
    if (IN_SLOT(vr, VR_CENTRE_US)) { *v = c->cal[vr - VR_CENTRE_US].centre_us; return MODEL_OK; }
    if (IN_SLOT(vr, VR_US_PER_DEG)) { *v = c->cal[vr - VR_US_PER_DEG].us_per_deg; return MODEL_OK; }
    if (IN_SLOT(vr, VR_MIN_US)) { *v = c->cal[vr - VR_MIN_US].min_us; return MODEL_OK; }
    if (IN_SLOT(vr, VR_MAX_US)) { *v = c->cal[vr - VR_MAX_US].max_us; return MODEL_OK; }
    switch (vr) {
    case VR_PHYSICS_DT_S: *v = c->physics_dt_s; return MODEL_OK;
    case VR_PWM_HZ: *v = c->sp.pwm_hz; return MODEL_OK;
    case VR_SPEED_RAD_S: *v = c->sp.speed_rad_s; return MODEL_OK;
    case VR_DEADBAND_US: *v = c->sp.deadband_us; return MODEL_OK;
    case VR_DELAY_S: *v = c->sp.delay_s; return MODEL_OK;
    case VR_TIMEOUT_S: *v = c->sp.timeout_s; return MODEL_OK;
    default: break;
    }
    int is_output = IN_SLOT(vr, VR_ANGLE_RAD) || IN_SLOT(vr, VR_VELOCITY_RAD_S) || vr == VR_TORSO_HEIGHT_M ||
                    vr == VR_TORSO_PITCH_RAD || vr == VR_X_M;
    if (!is_output) return ERR(c, "getReal/getFloat64: unknown value reference %u", vr);
    if (need_model(c, vr) != MODEL_OK) return MODEL_ERROR;
    if (IN_SLOT(vr, VR_ANGLE_RAD)) {
        int i = c->servo_of[vr - VR_ANGLE_RAD];
        *v = i < 0 ? 0.0 : c->d->qpos[c->qadr[i]];
    } else if (IN_SLOT(vr, VR_VELOCITY_RAD_S)) {
        int i = c->servo_of[vr - VR_VELOCITY_RAD_S];
        *v = i < 0 ? 0.0 : c->d->qvel[c->dadr[i]];
    } else if (vr == VR_TORSO_HEIGHT_M) {
        *v = c->d->site_xpos[3 * c->hip_site + 2];
    } else if (vr == VR_TORSO_PITCH_RAD) {
        const double *r = c->d->xmat + 9 * c->torso; /* row-major 3x3 */
        *v = atan2(r[2], r[8]);
    } else {
        *v = c->d->site_xpos[3 * c->hip_site + 0] - c->x0_m;
    }
    return MODEL_OK;
}

static int param_locked(Model *c, ValueReference vr, ModelPhase phase) {
    if (phase == PHASE_INSTANTIATED || phase == PHASE_INITIALIZATION) return 0;
    model_log(c->log, MODEL_ERROR, "logStatusError", "value reference %u is a fixed parameter: it can only be set before the end of initialization", vr);
    return 1;
}

/* A fixed parameter changed during initialization after the model was built early: rebuild at exitInit. */
static void params_changed(Model *c) {
    if (loaded(c)) free_model(c);
}

ModelStatus model_set_float64(Model *c, ValueReference vr, double v, ModelPhase phase) {
    if (IN_SLOT(vr, VR_PULSE_US)) {
        int j = vr - VR_PULSE_US;
        if (!servo_cal_accepts(&c->cal[j], v)) {
            c->inputs_rejected++;
            return ERR(c, "%s_pulse_us = %g rejected (not applied): must be finite and in [min_us, max_us] = [%g, %g]",
                       SLOT_NAMES[j], v, c->cal[j].min_us, c->cal[j].max_us);
        }
        c->pulse_us[j] = v;
        return MODEL_OK;
    }
    int is_param = IN_SLOT(vr, VR_CENTRE_US) || IN_SLOT(vr, VR_US_PER_DEG) || IN_SLOT(vr, VR_MIN_US) ||
                   IN_SLOT(vr, VR_MAX_US) || vr == VR_PHYSICS_DT_S || vr == VR_PWM_HZ || vr == VR_SPEED_RAD_S ||
                   vr == VR_DEADBAND_US || vr == VR_DELAY_S || vr == VR_TIMEOUT_S;
    if (!is_param) return ERR(c, "setReal/setFloat64: value reference %u is not a Real input or parameter", vr);
    if (param_locked(c, vr, phase)) return MODEL_ERROR;
    if (!isfinite(v)) {
        c->inputs_rejected++;
        return ERR(c, "value reference %u: %g rejected: parameters must be finite", vr, v);
    }
    params_changed(c);
    if (IN_SLOT(vr, VR_CENTRE_US)) c->cal[vr - VR_CENTRE_US].centre_us = v;
    else if (IN_SLOT(vr, VR_US_PER_DEG)) c->cal[vr - VR_US_PER_DEG].us_per_deg = v;
    else if (IN_SLOT(vr, VR_MIN_US)) c->cal[vr - VR_MIN_US].min_us = v;
    else if (IN_SLOT(vr, VR_MAX_US)) c->cal[vr - VR_MAX_US].max_us = v;
    else if (vr == VR_PHYSICS_DT_S) c->physics_dt_s = v;
    else if (vr == VR_PWM_HZ) c->sp.pwm_hz = v;
    else if (vr == VR_SPEED_RAD_S) c->sp.speed_rad_s = v;
    else if (vr == VR_DEADBAND_US) c->sp.deadband_us = v;
    else if (vr == VR_DELAY_S) c->sp.delay_s = v;
    else c->sp.timeout_s = v;
    return MODEL_OK;
}

ModelStatus model_get_int32(Model *c, ValueReference vr, int32_t *v) {
    if (IN_SLOT(vr, VR_SIGN)) { *v = (int)c->cal[vr - VR_SIGN].sign; return MODEL_OK; }
    switch (vr) {
    case VR_COMMAND_SEQ: *v = c->command_seq; return MODEL_OK;
    case VR_FORCE_SAFE: *v = c->force_safe; return MODEL_OK;
    case VR_ROOT: *v = c->root; return MODEL_OK;
    case VR_SAFE_STATE: *v = c->sp.safe_state; return MODEL_OK;
    case VR_QUEUE_LEN: *v = c->sp.queue_len; return MODEL_OK;
    case VR_COMMAND_MODE: *v = c->command_mode; return MODEL_OK;
    case VR_INPUTS_REJECTED: *v = (int)(c->inputs_rejected > 2147483647LL ? 2147483647LL : c->inputs_rejected); return MODEL_OK;
    default: break;
    }
    if (!IN_SLOT(vr, VR_STATUS) && vr != VR_PULSES_REJECTED) return ERR(c, "getInteger/getInt32: unknown value reference %u", vr);
    if (need_model(c, vr) != MODEL_OK) return MODEL_ERROR;
    if (vr == VR_PULSES_REJECTED) {
        long long r = servo_rejected_total(c->servos);
        *v = (int)(r > 2147483647LL ? 2147483647LL : r);
    } else {
        int i = c->servo_of[vr - VR_STATUS];
        *v = i < 0 ? SERVO_LIMP : c->servos->status[i];
    }
    return MODEL_OK;
}

ModelStatus model_set_int32(Model *c, ValueReference vr, int32_t v, ModelPhase phase) {
    if (vr == VR_COMMAND_SEQ) { c->command_seq = v; return MODEL_OK; }
    if (vr == VR_FORCE_SAFE) {
        if (v < 0 || v > 2) { c->inputs_rejected++; return ERR(c, "force_safe = %d rejected: allowed 0 (none), 1 (safe state), 2 (limp)", v); }
        c->force_safe = v;
        return MODEL_OK;
    }
    int is_param = IN_SLOT(vr, VR_SIGN) || vr == VR_ROOT || vr == VR_SAFE_STATE || vr == VR_QUEUE_LEN || vr == VR_COMMAND_MODE;
    if (!is_param) return ERR(c, "setInteger/setInt32: value reference %u is not an Integer input or parameter", vr);
    if (param_locked(c, vr, phase)) return MODEL_ERROR;
    const char *bad = NULL;
    if (IN_SLOT(vr, VR_SIGN) && v != 1 && v != -1) bad = "sign: allowed 1 or -1";
    if (vr == VR_ROOT && v != 0 && v != 1) bad = "root: allowed 0 (boom), 1 (planar)";
    if (vr == VR_SAFE_STATE && v != SERVO_LIMP && v != SERVO_HOLD) bad = "safe_state: allowed 1 (limp), 2 (hold)";
    if (vr == VR_QUEUE_LEN && (v < 1 || v > SERVO_QUEUE_MAX)) bad = "queue_len: allowed 1..1024";
    if (vr == VR_COMMAND_MODE && v != 0 && v != 1) bad = "command_mode: allowed 0 (held), 1 (counted)";
    if (bad) { c->inputs_rejected++; return ERR(c, "value reference %u = %d rejected: %s", vr, v, bad); }
    params_changed(c);
    if (IN_SLOT(vr, VR_SIGN)) c->cal[vr - VR_SIGN].sign = (double)v;
    else if (vr == VR_ROOT) c->root = v;
    else if (vr == VR_SAFE_STATE) c->sp.safe_state = v;
    else if (vr == VR_QUEUE_LEN) c->sp.queue_len = v;
    else c->command_mode = v;
    return MODEL_OK;
}

ModelStatus model_get_boolean(Model *c, ValueReference vr, bool *v) {
    if (IN_SLOT(vr, VR_ENABLED)) { *v = c->enabled[vr - VR_ENABLED]; return MODEL_OK; }
    if (vr == VR_ANKLES_DRIVEN) { *v = c->ankles_driven; return MODEL_OK; }
    if (vr != VR_CONTACT_LEFT && vr != VR_CONTACT_RIGHT) return ERR(c, "getBoolean: unknown value reference %u", vr);
    if (need_model(c, vr) != MODEL_OK) return MODEL_ERROR;
    *v = contact(c, vr == VR_CONTACT_LEFT ? 0 : 1);
    return MODEL_OK;
}

ModelStatus model_set_boolean(Model *c, ValueReference vr, bool v, ModelPhase phase) {
    if (IN_SLOT(vr, VR_ENABLED)) { c->enabled[vr - VR_ENABLED] = v != 0; return MODEL_OK; }
    if (vr != VR_ANKLES_DRIVEN) return ERR(c, "setBoolean: value reference %u is not a Boolean input or parameter", vr);
    if (param_locked(c, vr, phase)) return MODEL_ERROR;
    params_changed(c);
    c->ankles_driven = v != 0;
    return MODEL_OK;
}
